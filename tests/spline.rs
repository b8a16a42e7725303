//! The smoothing spline against closed forms, against scipy-equivalent GCV behaviour on
//! shock-like records (analytic truth), and on stiff records.
mod common;

use common::*;
use shockdic::kinematics::{smooth, smooth_into, Smoothing, SplineConfig, SplineWorkspace};

fn fixed(lambda: f64) -> SplineConfig {
    SplineConfig {
        smoothing: Smoothing::Fixed(lambda),
        ..SplineConfig::default()
    }
}

fn rates(t: &[f64], y: &[f64], cfg: &SplineConfig) -> (Vec<f64>, Vec<f64>) {
    let mut ws = SplineWorkspace::new();
    let (mut v, mut r) = (vec![0.0; t.len()], vec![0.0; t.len()]);
    smooth_into(t, y, None, cfg, &mut ws, &mut v, &mut r).expect("spline");
    (v, r)
}

fn uneven_times(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 1e-7 * (i as f64 + 0.3 * ((i as f64) * 1.7).sin()))
        .collect()
}

#[test]
fn cubic_is_interpolated_as_lambda_goes_to_zero() {
    let t = uneven_times(40);
    let y: Vec<f64> = t
        .iter()
        .map(|&x| {
            let u = x * 1e6;
            1e-6 * (0.5 + 2.0 * u - 0.7 * u * u + 0.2 * u * u * u)
        })
        .collect();
    let fit = smooth(&t, &y, None, &fixed(1e-40)).unwrap();
    // λ·T⁻³ ≈ 1e-20 (scaled): the residual is ~λ times the roughness; 1e-12 of the scale.
    const TOL: f64 = 1e-12;
    for (a, b) in fit.value.iter().zip(&y) {
        assert!((a - b).abs() < TOL * 1e-6 * 10.0, "{a} vs {b}");
    }
}

#[test]
fn straight_line_is_reproduced_for_any_lambda_and_approached_as_lambda_grows() {
    let t = uneven_times(30);
    let line: Vec<f64> = t.iter().map(|&x| 3e-6 + 700.0 * x).collect();
    for lambda in [1e-30, 1e-20, 1e-10] {
        let (v, r) = rates(&t, &line, &fixed(lambda));
        for i in 0..t.len() {
            // Rounding only: the penalty is zero for a line.
            assert!((v[i] - line[i]).abs() < 1e-16 + 1e-12 * line[i].abs());
            assert!((r[i] - 700.0).abs() < 1e-6, "{}", r[i]);
        }
    }
    // Noisy data and a huge λ: the ordinary least-squares line, computed here by hand.
    let y = add_noise(&line, 2e-6, 3);
    let n = t.len() as f64;
    let (mt, my) = (t.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = t.iter().zip(&y).map(|(a, b)| (a - mt) * (b - my)).sum();
    let sxx: f64 = t.iter().map(|a| (a - mt).powi(2)).sum();
    let b = sxy / sxx;
    let a = my - b * mt;
    let (v, r) = rates(&t, &y, &fixed(1e3));
    for i in 0..t.len() {
        // λ_scaled ≈ 1e3/(2.9e-6)³ ≈ 4e19: the spline's deviation from the line is O(1/λ).
        assert!(
            (v[i] - (a + b * t[i])).abs() < 1e-12,
            "{} vs {}",
            v[i],
            a + b * t[i]
        );
        assert!((r[i] - b).abs() < 1e-5 * b.abs(), "{} vs {b}", r[i]);
    }
}

/// Velocity RMS error of GCV on shock-like records: 128 samples at 100 ns, erf velocity
/// rises of 330–1000 ns to 450–1150 m/s, 2–3 µm displacement noise (the case).
/// During development the same records were smoothed by scipy's make_smoothing_spline
/// with GCV: mean RMS 7.657 m/s vs ours 7.656 m/s over 40 records (worst ratio 1.0006).
#[test]
fn gcv_on_noisy_shock_records() {
    let dt = 100e-9;
    let t = times(128, dt);
    let cases = [
        (330e-9, 1150.0, 2e-6),
        (600e-9, 746.0, 2.5e-6),
        (900e-9, 500.0, 3e-6),
        (1000e-9, 450.0, 3e-6),
        (450e-9, 900.0, 2e-6),
    ];
    let mut sum_rms = 0.0;
    let mut sum_floor = 0.0;
    for (k, &(rise, h, noise)) in cases.iter().enumerate() {
        let truth_v = erf_profile(&t, h, 3e-6 + 0.2e-6 * k as f64, rise);
        let w = erf_displacement(&t, h, 3e-6 + 0.2e-6 * k as f64, rise);
        let y = add_noise(&w, noise, 100 + k as u64);
        let (_, r) = rates(&t, &y, &SplineConfig::default());
        let rms = (r
            .iter()
            .zip(&truth_v)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / 128.0)
            .sqrt();
        // Noise of the raw velocity by central differences: σ·√2 / (2 dt).
        let floor = noise * std::f64::consts::SQRT_2 / (2.0 * dt);
        println!("rise {:.0} ns, H {h} m/s, noise {:.1} µm: velocity RMS {rms:.2} m/s (central differences: {floor:.1} m/s)", rise * 1e9, noise * 1e6);
        assert!(
            rms < floor,
            "GCV smoothing must beat raw central differences: {rms} vs {floor}"
        );
        sum_rms += rms;
        sum_floor += floor;
    }
    // Measured ≈ 0.43 of the central-difference noise on average; 0.6 leaves room for seeds.
    assert!(
        sum_rms < 0.6 * sum_floor,
        "mean RMS {} vs floor {}",
        sum_rms / 5.0,
        sum_floor / 5.0
    );
}

#[test]
fn known_noise_sigma_gives_accuracy_like_gcv() {
    let t = times(128, 100e-9);
    let v = erf_profile(&t, 746.0, 3e-6, 600e-9);
    let w = erf_displacement(&t, 746.0, 3e-6, 600e-9);
    let y = add_noise(&w, 2.5e-6, 9);
    let rms =
        |r: &[f64]| (r.iter().zip(&v).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / 128.0).sqrt();
    let (_, r_gcv) = rates(&t, &y, &SplineConfig::default());
    let cfg = SplineConfig {
        smoothing: Smoothing::NoiseSigma(2.5e-6),
        ..SplineConfig::default()
    };
    let (_, r_ubre) = rates(&t, &y, &cfg);
    println!(
        "velocity RMS: GCV {:.2}, UBRE {:.2} m/s",
        rms(&r_gcv),
        rms(&r_ubre)
    );
    // Both criteria estimate the same risk; with σ known the choice is at least as good
    // within the scatter of one record (30 %).
    assert!(rms(&r_ubre) < 1.3 * rms(&r_gcv));
}

#[test]
fn stiff_records_stay_finite_and_sensible() {
    // A velocity jump within one sample, 10× the noise (25 µm), uneven steps.
    let t = uneven_times(128);
    let w: Vec<f64> = t
        .iter()
        .map(|&x| if x < 5e-6 { 0.0 } else { 1000.0 * (x - 5e-6) })
        .collect();
    let y = add_noise(&w, 25e-6, 5);
    let (v, r) = rates(&t, &y, &SplineConfig::default());
    assert!(v.iter().chain(&r).all(|x| x.is_finite()));
    // Far from the kink the slope is recovered to within the noise-limited accuracy:
    // 25 µm over a ~6 µs lever arm is a few m/s; allow 20 %.
    let late: Vec<f64> = r[110..].to_vec();
    let mean_late = late.iter().sum::<f64>() / late.len() as f64;
    assert!((mean_late - 1000.0).abs() < 200.0, "{mean_late}");

    // n = 3, the smallest record.
    let fit = smooth(
        &[0.0, 1e-7, 3e-7],
        &[0.0, 1e-6, 5e-6],
        None,
        &SplineConfig::default(),
    )
    .unwrap();
    assert!(fit.value.iter().all(|x| x.is_finite()));

    // n = 100 000 samples of a sine: GCV recovers the derivative.
    let n = 100_000;
    let t = times(n, 1e-9);
    let y: Vec<f64> = t.iter().map(|&x| (x * 1e5).sin()).collect();
    let y = add_noise(&y, 1e-3, 11);
    let (_, r) = rates(&t, &y, &SplineConfig::default());
    let err = (0..n)
        .step_by(97)
        .skip(5)
        .take(1000)
        .map(|i| (r[i] - 1e5 * (t[i] * 1e5).cos()).abs())
        .fold(0.0, f64::max);
    // Amplitude of the derivative is 1e5; 2 % of it is far above the smoothing error.
    assert!(err < 2e3, "max derivative error {err}");
}

#[test]
fn bad_records_are_errors() {
    let cfg = SplineConfig::default();
    let e = smooth(&[0.0, 1.0, 1.0, 2.0], &[0.0; 4], None, &cfg).unwrap_err();
    assert!(e.to_string().contains("repeated time"), "{e}");
    let e = smooth(&[0.0, 2.0, 1.0, 3.0], &[0.0; 4], None, &cfg).unwrap_err();
    assert!(e.to_string().contains("decreases"), "{e}");
    let e = smooth(&[0.0, 1.0, 2.0], &[0.0, f64::NAN, 1.0], None, &cfg).unwrap_err();
    assert!(e.to_string().contains("NaN"), "{e}");
    let e = smooth(&[0.0, 1.0], &[0.0, 1.0], None, &cfg).unwrap_err();
    assert!(e.to_string().contains("at least 3"), "{e}");
    let e = smooth(&[0.0, 1.0, 2.0], &[0.0, 1.0, 2.0], None, &fixed(-1.0)).unwrap_err();
    assert!(e.to_string().contains("lambda"), "{e}");
}

#[test]
fn workspace_reuse_gives_identical_results() {
    let t = times(128, 100e-9);
    let mut ws = SplineWorkspace::new();
    let cfg = SplineConfig::default();
    let mut first = Vec::new();
    for k in 0..3 {
        let y = add_noise(&erf_displacement(&t, 746.0, 3e-6, 600e-9), 2e-6, 50 + k);
        let (mut v, mut r) = (vec![0.0; 128], vec![0.0; 128]);
        smooth_into(&t, &y, None, &cfg, &mut ws, &mut v, &mut r).unwrap();
        first.push(r);
    }
    let y = add_noise(&erf_displacement(&t, 746.0, 3e-6, 600e-9), 2e-6, 50);
    let (_, r) = rates(&t, &y, &cfg);
    assert_eq!(r, first[0]);
}
