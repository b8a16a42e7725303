//! The rise estimator against synthetic records with a known answer: Monte Carlo over white
//! noise on erf and "lazy S" rises, compared with the truth of the noise-free curve and with a
//! least-squares fit of the true model shape to the same draws.
mod common;

use common::*;
use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use shockdic::metrics::{
    estimate_rise, estimate_rise_with, find_plateau, FitFailure, PlateauConfig, RiseConfig,
    RiseMethod,
};

/// Draws per case: the scatter is then known to ~3 % (1/√(2·500)) and the mean bias to
/// 0.045 scatters.
const DRAWS: usize = 500;
/// The acceptance: mean arrival bias below 0.2 of the estimator's own scatter (4.5
/// standard errors of the Monte-Carlo mean, so a real bias of 0.2 is not missed by chance).
const MAX_BIAS_OVER_SCATTER: f64 = 0.2;
/// The acceptance: scatter at most 1.5 times that of a fit of the true model shape.
const MAX_SCATTER_RATIO: f64 = 1.5;
/// The acceptance: the stated standard error (RMS over draws) within 25 % of the
/// Monte-Carlo scatter (which itself is known to ~3 %).
const SE_RATIO_TOL: f64 = 0.25;
/// Fraction of draws that may fall back to the crossing method on records the model fits
/// (the lack-of-fit test is set at 4σ; a few in 500 is already suspicious).
const MAX_FALLBACK_FRACTION: f64 = 0.01;

#[derive(Clone, Copy, Debug)]
enum Shape {
    Erf,
    /// erf × (1 − a·exp(−(t − t10)₊/τ)), as in tests/metrics.rs.
    LazyS {
        a: f64,
        tau: f64,
    },
}

#[derive(Clone, Copy, Debug)]
struct Case {
    name: &'static str,
    shape: Shape,
    dt: f64,
    /// 10–90 time of the erf factor, s.
    rise: f64,
    plateau: f64,
    /// Noise standard deviation as a fraction of the plateau.
    noise: f64,
    /// The erf's 10 % point before the per-draw sub-sample shift, s.
    t10: f64,
    /// Samples in the record.
    n: usize,
}

fn shape_value(shape: Shape, x: f64, h: f64, t10: f64, rise: f64) -> f64 {
    let s = rise / (2.0 * Z90);
    let tm = t10 + Z90 * s;
    let e = 0.5 * h * (1.0 + libm::erf((x - tm) / (std::f64::consts::SQRT_2 * s)));
    match shape {
        Shape::Erf => e,
        Shape::LazyS { a, tau } => e * (1.0 - a * (-(x - t10).max(0.0) / tau).exp()),
    }
}

/// The time where a monotonic `f` crosses `level` on `[lo, hi]`, by bisection.
fn bisect(f: impl Fn(f64) -> f64, level: f64, mut lo: f64, mut hi: f64) -> f64 {
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < level {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Reference: Levenberg–Marquardt fit of `model(p, x)` (x in µs, y in plateau units) with a
/// numerical Jacobian, started at the truth.
fn lm(model: &dyn Fn(&[f64], f64) -> f64, p0: &[f64], x: &[f64], y: &[f64]) -> Vec<f64> {
    let np = p0.len();
    let mut p = p0.to_vec();
    let cost = |p: &[f64]| -> f64 {
        x.iter()
            .zip(y)
            .map(|(&xi, &yi)| (yi - model(p, xi)).powi(2))
            .sum()
    };
    let mut c = cost(&p);
    let mut lambda = 1e-3;
    for _ in 0..100 {
        let mut j = DMatrix::zeros(x.len(), np);
        let r = DVector::from_iterator(
            x.len(),
            x.iter().zip(y).map(|(&xi, &yi)| yi - model(&p, xi)),
        );
        for k in 0..np {
            let h = 1e-6 * (1.0 + p[k].abs());
            let (mut pp, mut pm) = (p.clone(), p.clone());
            pp[k] += h;
            pm[k] -= h;
            for (i, &xi) in x.iter().enumerate() {
                j[(i, k)] = (model(&pp, xi) - model(&pm, xi)) / (2.0 * h);
            }
        }
        let jtj = j.transpose() * &j;
        let jtr = j.transpose() * r;
        let mut improved = false;
        while lambda < 1e10 {
            let mut m = jtj.clone();
            for k in 0..np {
                m[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let step = m.cholesky().map(|ch| ch.solve(&jtr));
            if let Some(step) = step {
                let trial: Vec<f64> = p.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
                let ct = cost(&trial);
                if ct <= c {
                    let done = (c - ct) <= 1e-13 * c;
                    p = trial;
                    c = ct;
                    lambda = (lambda * 0.1).max(1e-12);
                    improved = !done;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    p
}

/// A model `y(p, x)` of the reference fit.
type Model = dyn Fn(&[f64], f64) -> f64;

struct Stats {
    mean: f64,
    sd: f64,
}

fn stats(v: &[f64]) -> Stats {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
    Stats { mean, sd }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

fn run_case(case: &Case, seed: u64) -> Vec<String> {
    let t = times(case.n, case.dt);
    let h = case.plateau;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let noise = Normal::new(0.0, case.noise * h).expect("valid sigma");
    let (mut err_a, mut err_r, mut se_a, mut se_r) = (vec![], vec![], vec![], vec![]);
    let (mut ref_a, mut ref_r) = (vec![], vec![]);
    let (mut cross_a, mut cross_se) = (vec![], vec![]);
    let (mut fallbacks, mut erf_fits) = (0, 0);
    // The default plateau search takes the earliest window within 1.5× of the flattest; under
    // 2 % noise that can be a window still on a slow erf's top, which then fails the drift
    // check. This test is about the rise, so it asks for the flattest window.
    let plateau_cfg = PlateauConfig {
        spread_factor: 1.0,
        ..PlateauConfig::default()
    };
    let t_end = t[case.n - 1];
    for _ in 0..DRAWS {
        // A fresh sub-sample phase each draw: the bias must not depend on where the samples fall.
        let t10 = case.t10 + rng.random::<f64>() * case.dt;
        let curve = |x: f64| shape_value(case.shape, x, h, t10, case.rise);
        let true10 = bisect(curve, 0.1 * h, 0.0, t_end);
        let true90 = bisect(curve, 0.9 * h, 0.0, t_end);
        let v: Vec<f64> = t
            .iter()
            .map(|&x| curve(x) + noise.sample(&mut rng))
            .collect();
        let plateau = find_plateau(&t, &v, &plateau_cfg).expect("plateau");
        let est = estimate_rise(&t, &v, &plateau).expect("rise");
        if !matches!(
            est.method,
            RiseMethod::SplitNormalFit | RiseMethod::ErfFit(_)
        ) {
            fallbacks += 1;
        }
        if matches!(est.method, RiseMethod::ErfFit(_)) {
            erf_fits += 1;
        }
        // The crossing method on the same draw, for comparison only.
        let crossing_only = RiseConfig {
            model_fit: false,
            ..RiseConfig::default()
        };
        let cr = estimate_rise_with(&t, &v, &plateau, &crossing_only).expect("crossing");
        cross_a.push(cr.arrival_time_s - true10);
        cross_se.push(cr.arrival_time_se_s);
        err_a.push(est.arrival_time_s - true10);
        err_r.push(est.rise_time_s - (true90 - true10));
        se_a.push(est.arrival_time_se_s);
        se_r.push(est.rise_time_se_s);

        // The reference: the true shape with free baseline, amplitude, timing and width (and
        // for the lazy S its amplitude and decay time), in µs and plateau units.
        let x: Vec<f64> = t.iter().map(|&ti| ti * 1e6).collect();
        let y: Vec<f64> = v.iter().map(|&vi| vi / h).collect();
        let (p0, model): (Vec<f64>, Box<Model>) = match case.shape {
            Shape::Erf => (
                vec![0.0, 1.0, t10 * 1e6, case.rise * 1e6],
                Box::new(|p: &[f64], xi: f64| {
                    p[0] + shape_value(Shape::Erf, xi, p[1], p[2], p[3].abs())
                }),
            ),
            Shape::LazyS { a, tau } => (
                vec![0.0, 1.0, t10 * 1e6, case.rise * 1e6],
                Box::new(move |p: &[f64], xi: f64| {
                    p[0] + shape_value(
                        Shape::LazyS { a, tau: tau * 1e6 },
                        xi,
                        p[1],
                        p[2],
                        p[3].abs(),
                    )
                }),
            ),
        };
        let p = lm(&*model, &p0, &x, &y);
        let fitted = |xi: f64| model(&p, xi) - p[0];
        let r10 = bisect(fitted, 0.1 * p[1], 0.0, x[case.n - 1]) * 1e-6;
        let r90 = bisect(fitted, 0.9 * p[1], 0.0, x[case.n - 1]) * 1e-6;
        ref_a.push(r10 - true10);
        ref_r.push(r90 - r10 - (true90 - true10));
    }
    let (a, r) = (stats(&err_a), stats(&err_r));
    let (ra, rr) = (stats(&ref_a), stats(&ref_r));
    let (sea, ser) = (rms(&se_a), rms(&se_r));
    let ca = stats(&cross_a);
    println!(
        "{}: the crossing method's arrival: bias {:+.2} ns, scatter {:.2} ns, stated se {:.2} ns",
        case.name,
        ca.mean * 1e9,
        ca.sd * 1e9,
        rms(&cross_se) * 1e9
    );
    println!(
        "{}: arrival bias {:+.2} ns = {:+.3} scatter, scatter {:.2} ns = {:.3}× the true-model fit's \
         ({:.2} ns), stated se {:.2} ns = {:.3}× scatter; rise bias {:+.2} ns = {:+.3} scatter, \
         scatter {:.2} ns = {:.3}× the fit's ({:.2} ns), stated se {:.2} ns = {:.3}× scatter; \
         {erf_fits} of {DRAWS} took the symmetric erf, {fallbacks} the crossing",
        case.name,
        a.mean * 1e9,
        a.mean / a.sd,
        a.sd * 1e9,
        a.sd / ra.sd,
        ra.sd * 1e9,
        sea * 1e9,
        sea / a.sd,
        r.mean * 1e9,
        r.mean / r.sd,
        r.sd * 1e9,
        r.sd / rr.sd,
        rr.sd * 1e9,
        ser * 1e9,
        ser / r.sd,
    );
    let mut failures = Vec::new();
    let mut check = |ok: bool, what: &str| {
        if !ok {
            failures.push(format!("{}: {what}", case.name));
        }
    };
    check(
        (fallbacks as f64) <= MAX_FALLBACK_FRACTION * DRAWS as f64,
        "too many fallbacks",
    );
    check(a.mean.abs() < MAX_BIAS_OVER_SCATTER * a.sd, "arrival bias");
    check(a.sd <= MAX_SCATTER_RATIO * ra.sd, "arrival scatter");
    check((sea / a.sd - 1.0).abs() < SE_RATIO_TOL, "arrival se");
    // The same acceptance holds for the rise time in every case.
    check(r.mean.abs() < MAX_BIAS_OVER_SCATTER * r.sd, "rise bias");
    check(r.sd <= MAX_SCATTER_RATIO * rr.sd, "rise scatter");
    check((ser / r.sd - 1.0).abs() < SE_RATIO_TOL, "rise se");
    failures
}

const CASES: [Case; 6] = [
    // The failure: 10 m/s on 450 m/s at 20 ns, 1 µs rise (the crossing was 70 ns late).
    Case {
        name: "erf 20 ns, 1000 ns rise, 450 m/s, 2.2 %",
        shape: Shape::Erf,
        dt: 20e-9,
        rise: 1000e-9,
        plateau: 450.0,
        noise: 10.0 / 450.0,
        t10: 1.0e-6,
        n: 192,
    },
    Case {
        name: "erf 100 ns, 600 ns rise, 746 m/s, 1 %",
        shape: Shape::Erf,
        dt: 100e-9,
        rise: 600e-9,
        plateau: 746.0,
        noise: 0.01,
        t10: 2.0e-6,
        n: 128,
    },
    Case {
        name: "erf 100 ns, 330 ns rise, 1150 m/s, 3 %",
        shape: Shape::Erf,
        dt: 100e-9,
        rise: 330e-9,
        plateau: 1150.0,
        noise: 0.03,
        t10: 1.5e-6,
        n: 128,
    },
    Case {
        name: "lazy S 20 ns, 500 ns rise, 500 m/s, 2 %",
        shape: Shape::LazyS {
            a: 0.12,
            tau: 0.3e-6,
        },
        dt: 20e-9,
        rise: 500e-9,
        plateau: 500.0,
        noise: 0.02,
        t10: 0.4e-6,
        n: 128,
    },
    Case {
        name: "lazy S 100 ns, 900 ns rise, 500 m/s, 1 %",
        shape: Shape::LazyS {
            a: 0.12,
            tau: 0.6e-6,
        },
        dt: 100e-9,
        rise: 900e-9,
        plateau: 500.0,
        noise: 0.01,
        t10: 1.5e-6,
        n: 128,
    },
    Case {
        name: "lazy S 100 ns, 300 ns rise, 1150 m/s, 3 %",
        shape: Shape::LazyS {
            a: 0.15,
            tau: 0.4e-6,
        },
        dt: 100e-9,
        rise: 300e-9,
        plateau: 1150.0,
        noise: 0.03,
        t10: 1.5e-6,
        n: 128,
    },
];

#[test]
fn monte_carlo_bias_scatter_and_stated_errors() {
    let failures: Vec<String> = CASES
        .iter()
        .enumerate()
        .flat_map(|(k, case)| run_case(case, 20_000 + k as u64))
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Which method a record gets: the fit where the model describes it within its noise, the
/// crossing (exact up to interpolation) on a noise-free record of another shape.
#[test]
fn method_follows_the_record() {
    let t = times(128, 100e-9);
    let estimate = |v: &[f64]| {
        let plateau = find_plateau(&t, v, &PlateauConfig::default()).expect("plateau");
        estimate_rise(&t, v, &plateau).expect("rise")
    };
    let erf = erf_profile(&t, 746.0, 2.0e-6, 600e-9);
    let clean = estimate(&erf);
    assert_eq!(clean.method, RiseMethod::SplitNormalFit);
    // The model is exact for an erf: the fit recovers it to rounding, at 100 ns sampling where
    // the crossing's interpolation errs by up to dt²/8·|u''/u'| ≈ 10 ns.
    const EXACT_TOL_S: f64 = 1e-12;
    assert!((clean.arrival_time_s - 2.0e-6).abs() < EXACT_TOL_S);
    assert!((clean.rise_time_s - 600e-9).abs() < EXACT_TOL_S);
    assert_eq!(
        estimate(&add_noise(&erf, 7.46, 5)).method,
        RiseMethod::SplitNormalFit
    );
    // A noise-free tanh is not a split normal. Sampled every 10 ns its residuals are smooth and
    // the test rejects the fit: the crossing is exact there to dt²/8·|u''/u'| < 0.1 ns.
    let (tm, tau) = (2.3e-6, 150e-9);
    let tanh = |t: &[f64]| -> Vec<f64> {
        t.iter()
            .map(|&x| 373.0 * (1.0 + ((x - tm) / tau).tanh()))
            .collect()
    };
    let dense = times(1000, 10e-9);
    let plateau = find_plateau(&dense, &tanh(&dense), &PlateauConfig::default()).expect("plateau");
    let e = estimate_rise(&dense, &tanh(&dense), &plateau).expect("rise");
    assert_eq!(e.method, RiseMethod::Crossing(FitFailure::LackOfFit));
    // Sampled every 100 ns, only a few samples carry residuals and the test cannot see the
    // misfit: the fit is kept, and it is closer to the truth than the crossing is (2 vs 11 ns).
    let coarse = tanh(&t);
    let e = estimate(&coarse);
    assert_eq!(e.method, RiseMethod::SplitNormalFit);
    let plateau = find_plateau(&t, &coarse, &PlateauConfig::default()).expect("plateau");
    let crossing_only = RiseConfig {
        model_fit: false,
        ..RiseConfig::default()
    };
    let c = estimate_rise_with(&t, &coarse, &plateau, &crossing_only).expect("crossing");
    let (t10, rise) = (tm - tau * 0.8f64.atanh(), 2.0 * tau * 0.8f64.atanh());
    assert!((e.arrival_time_s - t10).abs() < (c.arrival_time_s - t10).abs());
    assert!((e.rise_time_s - rise).abs() < (c.rise_time_s - rise).abs());
}
