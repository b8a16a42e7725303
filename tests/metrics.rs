//! Shock metrics on analytic profiles against hand calculations, and the study's Table 4
//! rebuilt from erf profiles.
mod common;

use common::*;
use shockdic::metrics::{analyze, MetricsConfig};

/// Linear interpolation of a crossing between samples dt apart on a smooth rise errs by at
/// most dt²/8·|u''|/|u'|; for the dense (10 ns) erf cases below that is < 0.1 ns.
const DENSE_TIME_TOL: f64 = 0.5e-9;

fn cfg(h: f64, rho0: f64) -> MetricsConfig {
    MetricsConfig::new(h, rho0)
}

#[test]
fn erf_profile_noise_free_matches_hand_calculation() {
    let t = times(1200, 10e-9);
    let (h_level, t10, rise) = (746.0, 2.0e-6, 600e-9);
    let u = erf_profile(&t, h_level, t10, rise);
    let (h, rho0, c0, s) = (6.89e-3, RHO0_COMPOSITE, 2900.0, 1.49);
    let c = MetricsConfig {
        c0_mps: Some(c0),
        s: Some(s),
        ..cfg(h, rho0)
    };
    let m = analyze(&t, &u, &c).unwrap();
    // Hand calculation.
    let up = h_level / 2.0;
    let us = h / t10;
    let sigma = rho0 * us * up;
    // The plateau starts where a window's spread falls below 0.05 % of the level; what is
    // left of the erf's approach there biases the mean by well under 1e-4.
    assert!(
        (m.hugoniot_ufs_mps - h_level).abs() < 1e-4 * h_level,
        "{}",
        m.hugoniot_ufs_mps
    );
    assert!(
        (m.arrival_time_s - t10).abs() < DENSE_TIME_TOL,
        "{}",
        m.arrival_time_s
    );
    assert!(
        (m.rise_time_s - rise).abs() < DENSE_TIME_TOL,
        "{}",
        m.rise_time_s
    );
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    // Time errors of < 0.5 ns in 2 µs propagate to < 3e-4 relative.
    const REL: f64 = 1e-3;
    assert!(rel(m.shock_velocity_mps, us) < REL);
    assert!(rel(m.stress_pa, sigma) < REL);
    assert!(rel(m.strain, up / us) < REL);
    assert!(rel(m.strain_rate_per_s, sigma / (rise * rho0 * us * us)) < REL);
    assert!(rel(m.shock_viscosity_pa_s.unwrap(), 0.25 * s * sigma * rise) < REL);
    let bland = 3.0 * c0 * us * rise / (8.0 * s * up);
    assert!(rel(m.bland_min_thickness_m.unwrap(), bland) < REL);
    assert_eq!(m.thick_enough, Some(h >= bland));
}

#[test]
fn tanh_profile_with_contact_time() {
    // u = H/2 (1 + tanh((t − tm)/τ)): 10 % at tm − τ·atanh(0.8), 90 % at tm + τ·atanh(0.8).
    let t = times(1000, 10e-9);
    let (h_level, tm, tau, t0) = (1150.0, 3.0e-6, 150e-9, 0.4e-6);
    let u: Vec<f64> = t
        .iter()
        .map(|&x| 0.5 * h_level * (1.0 + ((x - tm) / tau).tanh()))
        .collect();
    let c = MetricsConfig {
        contact_time_s: t0,
        ..cfg(7.34e-3, RHO0_COMPOSITE)
    };
    let m = analyze(&t, &u, &c).unwrap();
    let a = 0.8f64.atanh();
    assert!((m.arrival_time_s - (tm - tau * a)).abs() < DENSE_TIME_TOL);
    assert!((m.rise_time_s - 2.0 * tau * a).abs() < DENSE_TIME_TOL);
    let us = 7.34e-3 / (tm - tau * a - t0);
    assert!((m.shock_velocity_mps - us).abs() < 1e-3 * us);
    assert!(m.bland_min_thickness_m.is_none() && m.shock_viscosity_pa_s.is_none());
}

#[test]
fn piecewise_linear_profile_is_exact() {
    // Zero until 1.03 µs, linear ramp to 500 m/s over 0.8 µs, then flat; 100 ns samples.
    // Linear interpolation is exact on a linear segment: t10 = 1.03 + 0.08 µs, Δt = 0.64 µs.
    let t = times(100, 100e-9);
    let (t0, tr, hl) = (1.03e-6, 0.8e-6, 500.0);
    let u: Vec<f64> = t
        .iter()
        .map(|&x| hl * ((x - t0) / tr).clamp(0.0, 1.0))
        .collect();
    let m = analyze(&t, &u, &cfg(6.23e-3, RHO0_COMPOSITE)).unwrap();
    assert!((m.hugoniot_ufs_mps - hl).abs() < 1e-9);
    assert!((m.arrival_time_s - (t0 + 0.1 * tr)).abs() < 1e-15);
    assert!((m.rise_time_s - 0.8 * tr).abs() < 1e-15);
}

#[test]
fn noisy_erf_profile_and_its_uncertainty() {
    let dt = 100e-9;
    let t = times(128, dt);
    let (h_level, t10, rise) = (746.0, 2.0e-6, 600e-9);
    let clean = erf_profile(&t, h_level, t10, rise);
    let mut arrivals = Vec::new();
    let mut rises = Vec::new();
    let mut se_a = 0.0;
    let mut se_r = 0.0;
    let runs = 200;
    for k in 0..runs {
        let u = add_noise(&clean, 0.01 * h_level, 1000 + k);
        let m = analyze(&t, &u, &cfg(6.89e-3, RHO0_COMPOSITE)).unwrap();
        // Plateau mean of ~90 samples with 7.5 m/s noise: se ≈ 0.8 m/s; 5 se.
        assert!(
            (m.hugoniot_ufs_mps - h_level).abs() < 4.0,
            "{}",
            m.hugoniot_ufs_mps
        );
        arrivals.push(m.arrival_time_s);
        rises.push(m.rise_time_s);
        se_a += m.arrival_time_se_s / runs as f64;
        se_r += m.rise_time_se_s / runs as f64;
    }
    let stats = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        (mean, sd)
    };
    let (ma, sa) = stats(&arrivals);
    let (mr, sr) = stats(&rises);
    println!(
        "arrival: mean {:.2} ns (true {:.2}), scatter {:.2} ns, reported se {:.2} ns",
        ma * 1e9,
        t10 * 1e9,
        sa * 1e9,
        se_a * 1e9
    );
    println!(
        "rise: mean {:.2} ns (true {:.2}), scatter {:.2} ns, reported se {:.2} ns",
        mr * 1e9,
        rise * 1e9,
        sr * 1e9,
        se_r * 1e9
    );
    // Bias of linear interpolation at 100 ns sampling of a 600 ns erf rise: ≲ dt²/8·|u''/u'|
    // ≈ 10 ns at the 10 % and 90 % points; the mean over 200 runs is within that.
    assert!((ma - t10).abs() < 12e-9);
    assert!((mr - rise).abs() < 20e-9);
    // The reported uncertainty describes the scatter (first-order propagation; within 40 %).
    assert!(se_a / sa > 0.6 && se_a / sa < 1.4, "{} vs {}", se_a, sa);
    assert!(se_r / sr > 0.6 && se_r / sr < 1.4, "{} vs {}", se_r, sr);
}

#[test]
fn overshoot_rounded_top_and_late_release() {
    let t = times(160, 50e-9);
    let (h_level, t10, rise) = (500.0, 1.5e-6, 500e-9);
    let base = erf_profile(&t, h_level, t10, rise);
    // Overshoot: +15 % Gaussian bump 300 ns after the 90 % point.
    let over: Vec<f64> = t
        .iter()
        .zip(&base)
        .map(|(&x, &u)| {
            u + 0.15 * h_level * (-((x - (t10 + rise + 0.3e-6)) / 0.25e-6).powi(2)).exp()
        })
        .collect();
    let m = analyze(&t, &over, &cfg(6.0e-3, RHO0_COMPOSITE)).unwrap();
    assert!(
        (m.hugoniot_ufs_mps - h_level).abs() < 0.005 * h_level,
        "overshoot: {}",
        m.hugoniot_ufs_mps
    );
    assert!(m.plateau.peak_mps > 1.1 * h_level);
    // Rounded "lazy S" top: the last 10 % approaches the plateau exponentially.
    let lazy: Vec<f64> = t
        .iter()
        .zip(&base)
        .map(|(&x, &u)| u * (1.0 - 0.12 * (-(x - t10).max(0.0) / 0.6e-6).exp()))
        .collect();
    let m = analyze(&t, &lazy, &cfg(6.0e-3, RHO0_COMPOSITE)).unwrap();
    assert!(
        (m.hugoniot_ufs_mps - h_level).abs() < 0.01 * h_level,
        "lazy S: {}",
        m.hugoniot_ufs_mps
    );
    // Late release: the plateau lasts to 5 µs, then the velocity falls to 40 %.
    let release: Vec<f64> = t
        .iter()
        .zip(&base)
        .map(|(&x, &u)| {
            if x > 5e-6 {
                u * (0.4 + 0.6 * (-(x - 5e-6) / 0.3e-6).exp())
            } else {
                u
            }
        })
        .collect();
    let noisy = add_noise(&release, 3.0, 77);
    let m = analyze(&t, &noisy, &cfg(6.0e-3, RHO0_COMPOSITE)).unwrap();
    assert!(
        (m.hugoniot_ufs_mps - h_level).abs() < 0.01 * h_level,
        "release: {}",
        m.hugoniot_ufs_mps
    );
    assert!(
        m.plateau.end_s <= 5.2e-6,
        "plateau runs into the release: {}",
        m.plateau.end_s
    );
}

#[test]
fn profiles_without_plateau_or_arrival_are_errors() {
    let t = times(100, 100e-9);
    let ramp: Vec<f64> = t.iter().map(|&x| 1e8 * x).collect();
    let e = analyze(&t, &ramp, &cfg(6e-3, 1500.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("never reaches a plateau"), "{e}");
    // The record ends during the rise.
    let u = erf_profile(&t, 700.0, 8.5e-6, 1e-6);
    let e = analyze(&t, &u, &cfg(6e-3, 1500.0)).unwrap_err().to_string();
    assert!(e.contains("plateau"), "{e}");
    let flat = vec![0.0; 100];
    let e = analyze(&t, &flat, &cfg(6e-3, 1500.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no shock"), "{e}");
    let e = analyze(&t, &ramp, &cfg(-1.0, 1500.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("thickness"), "{e}");
    let e = analyze(&t, &ramp, &cfg(6e-3, 0.0)).unwrap_err().to_string();
    assert!(e.contains("rho0"), "{e}");
}

/// Table 4 of the study: thickness (mm), steady u_fs (m/s), rise (ns), U_s (km/s), and the
/// published stress (GPa), strain and strain rate (1/s).
/// name, h (mm), u_fs (m/s), Δt (ns), U_s (km/s), σ (GPa), ε, ε̇ (1/s).
type Row = (&'static str, f64, f64, f64, f64, f64, f64, f64);
const TABLE4: [Row; 4] = [
    ("Mg-GPC-1", 9.03, 450.0, 1000.0, 3.22, 1.1, 0.069, 85795.0),
    ("Mg-GPC-2", 6.23, 500.0, 900.0, 3.28, 1.2, 0.076, 107166.0),
    ("Al-GPC", 6.89, 746.0, 600.0, 3.47, 1.9, 0.107, 253564.0),
    ("Cu-GPC", 7.34, 1150.0, 330.0, 3.75, 3.1, 0.153, 770560.0),
];

#[test]
fn table4_rebuilt_from_erf_profiles() {
    let t = times(128, 100e-9);
    for (k, &(name, h_mm, ufs, rise_ns, us_kms, sigma_gpa, strain, rate)) in
        TABLE4.iter().enumerate()
    {
        let h = h_mm * 1e-3;
        let us = us_kms * 1e3;
        let clean = erf_profile(&t, ufs, h / us, rise_ns * 1e-9);
        for (label, u) in [
            ("clean", clean.clone()),
            ("1% noise", add_noise(&clean, 0.01 * ufs, 40 + k as u64)),
        ] {
            let m = analyze(&t, &u, &cfg(h, RHO0_COMPOSITE)).unwrap();
            let rel = |a: f64, b: f64| (a - b).abs() / b;
            println!(
                "{name} ({label}): σ = {:.3} GPa (table {sigma_gpa}), ε = {:.4} (table {strain}), ε̇ = {:.0} 1/s (table {rate}), Us = {:.0} m/s, Δt = {:.0} ns",
                m.stress_pa / 1e9, m.strain, m.strain_rate_per_s, m.shock_velocity_mps, m.rise_time_s * 1e9
            );
            // The acceptance: σ and strain within 5 % of the table.
            assert!(
                rel(m.stress_pa / 1e9, sigma_gpa) < 0.05,
                "{name} {label} stress"
            );
            assert!(rel(m.strain, strain) < 0.05, "{name} {label} strain");
            // Strain rate follows eq. 5: σ/(Δt ρ0 Us²) = ε/Δt of the computed values.
            assert!(rel(m.strain_rate_per_s, m.strain / m.rise_time_s) < 1e-9);
        }
    }
}

/// The table's strain-rate column against its own eq. 5, `ε̇ = σ/(Δt ρ0 U_s²) = u_p/(U_s Δt)`,
/// from the table's own u_fs, U_s and Δt (a hand calculation). The equation gives
/// 69 876, 84 688, 179 155 and 464 646 1/s; the table lists values 23 %, 27 %, 42 % and 66 %
/// higher. shockdic follows the equation.
#[test]
fn table4_strain_rate_column_disagrees_with_eq5() {
    let expected_ratio = [1.228, 1.265, 1.415, 1.658];
    for (&(name, _, ufs, rise_ns, us_kms, _, _, rate), want) in TABLE4.iter().zip(expected_ratio) {
        let eq5 = (ufs / 2.0) / (us_kms * 1e3 * rise_ns * 1e-9);
        let ratio = rate / eq5;
        println!("{name}: eq. 5 gives {eq5:.0} 1/s, the table {rate} 1/s (×{ratio:.3})");
        assert!((ratio - want).abs() < 0.005, "{name}: {ratio}");
        assert!(
            ratio > 1.2,
            "the table and eq. 5 differ by more than 20 % in every row"
        );
    }
}
