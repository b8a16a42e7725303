//! Helpers shared by the integration tests: analytic shock profiles with known answers.
#![allow(dead_code)]

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Φ⁻¹(0.9) = √2·erfinv(0.8): the 10 % and 90 % points of an erf rise lie ±Z90·s from its
/// centre, so its 10–90 time is 2·Z90·s.
pub const Z90: f64 = 1.281_551_565_544_600_4;

/// Composite density of the study: 77 % PMMA (1186 kg/m³) + 23 % SLG (2480 kg/m³).
pub const RHO0_COMPOSITE: f64 = 0.77 * 1186.0 + 0.23 * 2480.0;

/// An erf free-surface velocity rise to `h_level` whose 10 % point is at `t10` and whose
/// 10–90 time is `rise`.
pub fn erf_profile(t: &[f64], h_level: f64, t10: f64, rise: f64) -> Vec<f64> {
    let s = rise / (2.0 * Z90);
    let tm = t10 + Z90 * s;
    t.iter()
        .map(|&x| 0.5 * h_level * (1.0 + libm::erf((x - tm) / (std::f64::consts::SQRT_2 * s))))
        .collect()
}

/// The displacement whose derivative is [`erf_profile`], zero at `t = 0`.
pub fn erf_displacement(t: &[f64], h_level: f64, t10: f64, rise: f64) -> Vec<f64> {
    let s = rise / (2.0 * Z90);
    let tm = t10 + Z90 * s;
    let prim = |x: f64| {
        let u = x - tm;
        0.5 * h_level
            * (u + u * libm::erf(u / (std::f64::consts::SQRT_2 * s))
                + (2.0 / std::f64::consts::PI).sqrt() * s * (-u * u / (2.0 * s * s)).exp())
    };
    let p0 = prim(0.0);
    t.iter().map(|&x| prim(x) - p0).collect()
}

/// Evenly spaced times `0, dt, …, (n−1)·dt`.
pub fn times(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|i| i as f64 * dt).collect()
}

/// Add seeded Gaussian noise of standard deviation `sigma`.
pub fn add_noise(y: &[f64], sigma: f64, seed: u64) -> Vec<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma).expect("valid sigma");
    y.iter().map(|v| v + normal.sample(&mut rng)).collect()
}
