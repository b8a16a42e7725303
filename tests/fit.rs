//! `fit` against closed-form least squares (solved here independently by an SVD of the
//! design matrix) on the study's four experiments (Table 4).
use nalgebra::{DMatrix, DVector};
use shockdic::metrics::fit::{fit_experiments, Experiment};

/// Table 4: name, u_fs (m/s), U_s (m/s), σ (GPa, as published), Δt (ns), ε̇ (1/s, as published).
const TABLE4: [(&str, f64, f64, f64, f64, f64); 4] = [
    ("Mg-GPC-1", 450.0, 3220.0, 1.1, 1000.0, 85795.0),
    ("Mg-GPC-2", 500.0, 3280.0, 1.2, 900.0, 107166.0),
    ("Al-GPC", 746.0, 3470.0, 1.9, 600.0, 253564.0),
    ("Cu-GPC", 1150.0, 3750.0, 3.1, 330.0, 770560.0),
];

fn experiments(published_rates: bool) -> Vec<Experiment> {
    TABLE4
        .iter()
        .map(|&(name, ufs, us, s, dt, rate)| Experiment {
            name: name.into(),
            up_mps: ufs / 2.0,
            shock_velocity_mps: us,
            stress_pa: s * 1e9,
            rise_time_s: dt * 1e-9,
            strain_rate_per_s: published_rates.then_some(rate),
        })
        .collect()
}

/// Least squares by SVD of [1 x], with se from s²(XᵀX)⁻¹.
fn reference(x: &[f64], y: &[f64]) -> (f64, f64, f64, f64) {
    let n = x.len();
    let design = DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { x[i] });
    let rhs = DVector::from_column_slice(y);
    let sol = design.clone().svd(true, true).solve(&rhs, 1e-14).unwrap();
    let resid = &rhs - &design * &sol;
    let s2 = resid.norm_squared() / (n as f64 - 2.0);
    let cov = (design.transpose() * &design).try_inverse().unwrap() * s2;
    (sol[0], sol[1], cov[(0, 0)].sqrt(), cov[(1, 1)].sqrt())
}

/// Agreement of two independent double-precision solutions of a 4-point, 2-parameter
/// problem: a few ulps times the condition number (≲ 1e4 here).
const TOL: f64 = 1e-9;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOL * (1.0 + b.abs())
}

#[test]
fn fits_match_closed_form_least_squares() {
    for published in [false, true] {
        let ex = experiments(published);
        let r = fit_experiments(&ex).unwrap();
        let up: Vec<f64> = ex.iter().map(|e| e.up_mps).collect();
        let us: Vec<f64> = ex.iter().map(|e| e.shock_velocity_mps).collect();
        let ls: Vec<f64> = ex.iter().map(|e| (e.stress_pa / 1e9).log10()).collect();
        let lt: Vec<f64> = ex.iter().map(|e| (e.rise_time_s * 1e9).log10()).collect();
        // Rates: published, or eq. 5 by hand: ε̇ = u_p/(U_s Δt).
        let lr: Vec<f64> = TABLE4
            .iter()
            .map(|&(_, ufs, us, _, dt, rate)| {
                if published {
                    rate
                } else {
                    ufs / 2.0 / (us * dt * 1e-9)
                }
            })
            .map(f64::log10)
            .collect();
        let (a, b, sa, sb) = reference(&up, &us);
        assert!(close(r.us_up.c0, a) && close(r.us_up.s, b));
        assert!(close(r.us_up.c0_se.unwrap(), sa) && close(r.us_up.s_se.unwrap(), sb));
        let (a, b, sa, sb) = reference(&ls, &lt);
        let f = r.rise_time_vs_stress;
        assert!(
            close(f.a, a)
                && close(f.b, b)
                && close(f.a_se.unwrap(), sa)
                && close(f.b_se.unwrap(), sb)
        );
        let (a, b, sa, sb) = reference(&lr, &ls);
        let f = r.stress_vs_strain_rate;
        assert!(
            close(f.a, a)
                && close(f.b, b)
                && close(f.a_se.unwrap(), sa)
                && close(f.b_se.unwrap(), sb)
        );
        assert!(close(r.strain_rate_exponent, 1.0 / b));
        println!(
            "{}: C0 = {:.0} m/s, S = {:.3}; rise: a = {:.3}, b = {:.3}; stress: a = {:.3}, b = {:.3}; exponent {:.3}",
            if published { "published strain rates" } else { "strain rates from eq. 5" },
            r.us_up.c0, r.us_up.s, r.rise_time_vs_stress.a, r.rise_time_vs_stress.b,
            r.stress_vs_strain_rate.a, r.stress_vs_strain_rate.b, r.strain_rate_exponent
        );
    }
}

/// Where the study's reported fits disagree with its own table. The rise-time law
/// (reported a = 3.03, b = −0.94) refits from Table 4 to a ≈ 3.05, b ≈ −1.05. The stress–
/// strain-rate law's slope (reported 0.49) refits to 0.47 with the published rates (0.55
/// with rates from eq. 5), but its intercept −4.4 is not reproduced in GPa (≈ −2.3), MPa
/// or Pa: the reported intercept is inconsistent with the reported data.
#[test]
fn study_reported_fits_versus_table4() {
    let r = fit_experiments(&experiments(true)).unwrap();
    let rise = r.rise_time_vs_stress;
    assert!((rise.a - 3.03).abs() < 0.05, "{}", rise.a);
    assert!((rise.b + 0.94).abs() < 0.15, "{}", rise.b);
    let st = r.stress_vs_strain_rate;
    assert!((st.b - 0.49).abs() < 0.03, "slope {}", st.b);
    assert!(
        (r.strain_rate_exponent - 2.04).abs() < 0.15,
        "{}",
        r.strain_rate_exponent
    );
    // Intercept in GPa, and what it would be in MPa and Pa (shift by 3 and 9 decades).
    for (unit, shift) in [("GPa", 0.0), ("MPa", 3.0), ("Pa", 9.0)] {
        let a = st.a + shift;
        println!("stress–strain-rate intercept with σ in {unit}: {a:.2} (study: −4.4)");
        assert!((a + 4.4).abs() > 1.0);
    }
}

#[test]
fn too_few_or_degenerate_experiments_are_errors() {
    let ex = experiments(false);
    let e = fit_experiments(&ex[..1]).unwrap_err().to_string();
    assert!(e.contains("at least two"), "{e}");
    let mut same = ex[..2].to_vec();
    same[1].up_mps = same[0].up_mps;
    let e = fit_experiments(&same).unwrap_err().to_string();
    assert!(e.contains("degenerate"), "{e}");
    let two = fit_experiments(&ex[..2]).unwrap();
    assert!(two.us_up.s_se.is_none());
    let mut bad = ex.clone();
    bad[2].stress_pa = -1.0;
    let e = fit_experiments(&bad).unwrap_err().to_string();
    assert!(e.contains("Al-GPC") && e.contains("stress_pa"), "{e}");
}
