//! Accuracy of the correlation engine on exactly rendered speckle images.
//!
//! Every image is rendered from the analytic speckle pattern of `shockdic::synthetic::speckle`
//! (pixel-area integrals, never interpolated), so the true displacement of every point is known.

use shockdic::correlation::{
    correlate, correlate_sequence, CorrelationConfig, Field, Interpolation, PointStatus, Roi,
    ShapeFunction,
};
use shockdic::io::Frame;
use shockdic::synthetic::speckle::{add_noise, SpeckleConfig, SpecklePattern};

/// S-curve acceptance of the issue: B-spline systematic error peak below 0.003 px.
const S_CURVE_PEAK_PX: f64 = 0.003;
/// Bilinear must be clearly worse: at least this many times the B-spline peak.
const BILINEAR_WORSE_FACTOR: f64 = 3.0;
/// Random error must be within 15 % of the noise floor √(2σ²/Σg²) (issue acceptance).
const NOISE_RATIO_TOL: f64 = 0.15;
/// Affine field acceptance: < 0.01 px RMS.
const AFFINE_RMS_PX: f64 = 0.01;
/// Gradients of a 1 % strain field recovered to 1e-3 (a 21 px subset resolves ~1e-3 easily
/// on noise-free images).
const AFFINE_GRADIENT_TOL: f64 = 1e-3;
/// Fraction of valid points required where the answer exists (issue: > 99 %).
const MIN_VALID_FRACTION: f64 = 0.99;
/// Noise-free translation accuracy after the initial guess + IC-GN (well below the S-curve
/// bound plus convergence tolerance).
const TRANSLATION_TOL_PX: f64 = 0.005;
/// Clear points of the flagging test (σ_n = 1, subset 15: σ_u ≈ 0.01 px): within 5σ.
const CLEAR_TOL_PX: f64 = 0.05;
/// The box-filter model of a subset ignores the uneven gradient weighting inside each
/// subset; 15 % (+ 0.003 px for the S-curve and edge effects) covers that scatter.
const SINE_MODEL_REL_TOL: f64 = 0.15;

fn pattern(w: usize, h: usize, seed: u64) -> SpecklePattern {
    let cfg = SpeckleConfig {
        seed,
        ..SpeckleConfig::default()
    };
    SpecklePattern::new(w, h, &cfg).expect("pattern")
}

fn valid(field: &Field) -> impl Iterator<Item = &shockdic::correlation::FieldPoint> {
    field.points.iter().filter(|p| p.status.is_valid())
}

/// Subset centres whose subsets stay `margin` px inside the frame's outer pixel centres.
fn inset(w: usize, h: usize, subset: usize, margin: usize) -> Option<Roi> {
    let m = subset / 2 + margin;
    Some(Roi {
        x0: m,
        y0: m,
        x1: w - 1 - m,
        y1: h - 1 - m,
    })
}

fn cfg(subset: usize, step: usize) -> CorrelationConfig {
    CorrelationConfig {
        subset_px: subset,
        step_px: step,
        ..CorrelationConfig::default()
    }
}

/// Mean error of u over valid points, and the valid fraction.
fn mean_u_error(field: &Field, u_true: f64) -> (f64, f64) {
    let errs: Vec<f64> = valid(field).map(|p| p.u - u_true).collect();
    let mean = errs.iter().sum::<f64>() / errs.len().max(1) as f64;
    (mean, errs.len() as f64 / field.points.len() as f64)
}

#[test]
fn s_curve_bspline_peak_below_3_millipixel_and_bilinear_worse() {
    let (w, h) = (100, 100);
    let pat = pattern(w, h, 11);
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut peak_b: f64 = 0.0;
    let mut peak_l: f64 = 0.0;
    let mut curve = Vec::new();
    for k in 0..=10 {
        let s = k as f64 / 10.0;
        let def = pat.render_translated(w, h, s, 0.0);
        let mut c = cfg(21, 6);
        c.search_px = 4;
        // Room for the 1 px shift beyond the 2 px border.
        c.roi = inset(w, h, 21, 4);
        let fb = correlate(&reference, &def, &c).expect("bspline");
        c.interpolation = Interpolation::Bilinear;
        let fl = correlate(&reference, &def, &c).expect("bilinear");
        let (eb, vb) = mean_u_error(&fb, s);
        let (el, vl) = mean_u_error(&fl, s);
        assert!(
            vb > MIN_VALID_FRACTION && vl > MIN_VALID_FRACTION,
            "valid {vb} {vl} at {s}"
        );
        peak_b = peak_b.max(eb.abs());
        peak_l = peak_l.max(el.abs());
        curve.push((s, eb, el));
    }
    eprintln!("S-curve (shift, bspline error, bilinear error) px:");
    for (s, eb, el) in &curve {
        eprintln!("  {s:.1}  {eb:+.5}  {el:+.5}");
    }
    eprintln!("S-curve peak: bspline {peak_b:.5} px, bilinear {peak_l:.5} px");
    assert!(
        peak_b < S_CURVE_PEAK_PX,
        "B-spline S-curve peak {peak_b} px"
    );
    assert!(
        peak_l > BILINEAR_WORSE_FACTOR * peak_b,
        "bilinear {peak_l} not clearly worse than B-spline {peak_b}"
    );
}

/// Exact derivative images ∂D/∂x of the pixel-integrated pattern (central difference of two
/// exact renderings shifted by ±h; error O(h²)).
fn gradients(pat: &SpecklePattern, w: usize, h: usize) -> (Vec<f64>, Vec<f64>) {
    let d = 0.01;
    let xp = pat.render_translated(w, h, -d, 0.0);
    let xm = pat.render_translated(w, h, d, 0.0);
    let yp = pat.render_translated(w, h, 0.0, -d);
    let ym = pat.render_translated(w, h, 0.0, d);
    let gx = xp
        .data
        .iter()
        .zip(&xm.data)
        .map(|(a, b)| (*a as f64 - *b as f64) / (2.0 * d));
    let gy = yp
        .data
        .iter()
        .zip(&ym.data)
        .map(|(a, b)| (*a as f64 - *b as f64) / (2.0 * d));
    (gx.collect(), gy.collect())
}

#[test]
fn random_error_matches_the_noise_floor() {
    let (w, h) = (128, 128);
    let sigma_n = 2.0;
    let pat = pattern(w, h, 21);
    let clean_ref = pat.render_translated(w, h, 0.0, 0.0);
    let clean_def = pat.render_translated(w, h, 1.0, 0.0);
    let (gx, gy) = gradients(&pat, w, h);
    let realisations = 6;
    let mut report = Vec::new();
    for (subset, shape) in [11usize, 17, 21, 31]
        .into_iter()
        .flat_map(|s| [(s, ShapeFunction::Affine), (s, ShapeFunction::Translation)])
    {
        let mut c = cfg(subset, 7);
        c.shape = shape;
        c.search_px = 4;
        c.noise_sigma = Some(sigma_n);
        c.roi = inset(w, h, subset, 4);
        // Keep every point: dropping the worst matches would bias the measured scatter low.
        c.min_cc = 0.0;
        c.min_texture_snr = 0.0;
        let mut sum_e2 = 0.0;
        let mut sum_p2 = 0.0;
        let mut sum_a2 = 0.0;
        let mut count = 0usize;
        for r in 0..realisations {
            let mut a = clean_ref.clone();
            let mut b = clean_def.clone();
            add_noise(&mut a, sigma_n, 1000 + r);
            add_noise(&mut b, sigma_n, 2000 + r);
            let f = correlate(&a, &b, &c).expect("correlate");
            let (_, vf) = mean_u_error(&f, 1.0);
            for p in f.points.iter().filter(|p| !p.status.is_valid()) {
                eprintln!(
                    "  subset {subset}: {} at ({}, {}) cc {:.3}",
                    p.status, p.x, p.y, p.cc
                );
            }
            assert!(vf > MIN_VALID_FRACTION, "subset {subset}: valid {vf}");
            for p in valid(&f) {
                let half = (subset / 2) as isize;
                let (cx, cy) = (p.x as isize, p.y as isize);
                let (mut sx, mut sy) = (0.0, 0.0);
                let mut hm = nalgebra::Matrix6::<f64>::zeros();
                for j in -half..=half {
                    for i in -half..=half {
                        let k = (cy + j) as usize * w + (cx + i) as usize;
                        sx += gx[k] * gx[k];
                        sy += gy[k] * gy[k];
                        let (a, b) = (i as f64, j as f64);
                        let jv = nalgebra::Vector6::new(
                            gx[k],
                            gx[k] * a,
                            gx[k] * b,
                            gy[k],
                            gy[k] * a,
                            gy[k] * b,
                        );
                        hm += jv * jv.transpose();
                    }
                }
                let hi = hm.try_inverse().expect("textured subset");
                let s2 = 2.0 * sigma_n * sigma_n;
                sum_e2 += (p.u - 1.0).powi(2) + p.v.powi(2);
                sum_p2 += s2 / sx + s2 / sy;
                sum_a2 += s2 * (hi[(0, 0)] + hi[(3, 3)]);
                count += 2;
            }
        }
        let measured = (sum_e2 / count as f64).sqrt();
        let predicted = (sum_p2 / count as f64).sqrt();
        let predicted_affine = (sum_a2 / count as f64).sqrt();
        report.push((subset, shape, measured, predicted, predicted_affine));
    }
    eprintln!(
        "random error (subset, shape, measured px, √(2σ²/Σg²) px, ratio, affine √(2σ²(H⁻¹)₀₀) px, ratio):"
    );
    for (s, sh, m, p, a) in &report {
        eprintln!(
            "  {s:2}  {sh:?}  {m:.5}  {p:.5}  {:.3}  {a:.5}  {:.3}",
            m / p,
            m / a
        );
    }
    // Each shape function against its own exact first-order prediction: the classic floor
    // √(2σ²/Σg²) for the translation, √(2σ²(H̃⁻¹)₀₀) for the affine warp (whose gradient
    // terms couple to the translation and raise the floor of small subsets).
    for (s, sh, m, p, a) in report {
        let predicted = match sh {
            ShapeFunction::Translation => p,
            _ => a,
        };
        assert!(
            (m / predicted - 1.0).abs() < NOISE_RATIO_TOL,
            "subset {s} {sh:?}: measured {m} vs predicted {predicted}"
        );
    }
}

#[test]
fn affine_field_is_recovered() {
    let (w, h) = (120, 120);
    let pat = pattern(w, h, 31);
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    // F = R(0.5°) · diag(1.01, 0.99) about the image centre.
    let th = 0.5f64.to_radians();
    let (c, s) = (th.cos(), th.sin());
    let f = [[c * 1.01, -s * 0.99], [s * 1.01, c * 0.99]];
    let det = f[0][0] * f[1][1] - f[0][1] * f[1][0];
    let fi = [
        [f[1][1] / det, -f[0][1] / det],
        [-f[1][0] / det, f[0][0] / det],
    ];
    let (xc, yc) = (59.5, 59.5);
    let def = pat.render_mapped(w, h, 5, |x, y| {
        let (dx, dy) = (x - xc, y - yc);
        (
            xc + fi[0][0] * dx + fi[0][1] * dy,
            yc + fi[1][0] * dx + fi[1][1] * dy,
        )
    });
    let mut cf = cfg(21, 4);
    cf.search_px = 4;
    let field = correlate(&reference, &def, &cf).expect("correlate");
    let mut e2 = 0.0;
    let mut n = 0usize;
    let mut inside = 0usize;
    for p in &field.points {
        let (dx, dy) = (p.x - xc, p.y - yc);
        let ut = (f[0][0] - 1.0) * dx + f[0][1] * dy;
        let vt = f[1][0] * dx + (f[1][1] - 1.0) * dy;
        // Only points whose deformed subset stays in the frame can be valid.
        let (xd, yd) = (p.x + ut, p.y + vt);
        if xd < 14.0 || yd < 14.0 || xd > (w - 15) as f64 || yd > (h - 15) as f64 {
            continue;
        }
        inside += 1;
        if !p.status.is_valid() {
            continue;
        }
        e2 += (p.u - ut).powi(2) + (p.v - vt).powi(2);
        n += 1;
        assert!(
            (p.du_dx - (f[0][0] - 1.0)).abs() < AFFINE_GRADIENT_TOL,
            "du_dx {}",
            p.du_dx
        );
        assert!(
            (p.du_dy - f[0][1]).abs() < AFFINE_GRADIENT_TOL,
            "du_dy {}",
            p.du_dy
        );
        assert!(
            (p.dv_dx - f[1][0]).abs() < AFFINE_GRADIENT_TOL,
            "dv_dx {}",
            p.dv_dx
        );
        assert!(
            (p.dv_dy - (f[1][1] - 1.0)).abs() < AFFINE_GRADIENT_TOL,
            "dv_dy {}",
            p.dv_dy
        );
    }
    let rms = (e2 / n as f64).sqrt();
    eprintln!("affine: RMS error {rms:.5} px over {n} of {inside} points");
    assert!(
        n as f64 > MIN_VALID_FRACTION * inside as f64,
        "{n} of {inside} valid"
    );
    assert!(rms < AFFINE_RMS_PX, "RMS {rms}");
}

#[test]
fn large_translation_is_found_by_the_initial_guess() {
    let (w, h) = (150, 110);
    let pat = pattern(w, h, 41);
    let (ut, vt) = (15.37, -4.61);
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    let def = pat.render_translated(w, h, ut, vt);
    let mut c = cfg(21, 2);
    // Centres whose deformed subset stays inside the frame.
    // (the default 2 px border included).
    c.roi = Some(Roi {
        x0: 12,
        y0: 17,
        x1: w - 13 - 16,
        y1: h - 13,
    });
    let field = correlate(&reference, &def, &c).expect("correlate");
    let frac = field.valid_count() as f64 / field.points.len() as f64;
    let max_err = valid(&field)
        .map(|p| (p.u - ut).abs().max((p.v - vt).abs()))
        .fold(0.0, f64::max);
    eprintln!(
        "15 px translation: {:.2} % valid, max error {max_err:.5} px, {:.2} iterations/point",
        100.0 * frac,
        field.mean_iterations()
    );
    assert!(frac > MIN_VALID_FRACTION, "valid fraction {frac}");
    assert!(max_err < TRANSLATION_TOL_PX, "max error {max_err}");
}

#[test]
fn sinusoidal_field_spatial_resolution() {
    let (w, h) = (160, 80);
    let amp = 0.3;
    let subset = 21usize;
    let pat = pattern(w, h, 51);
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut report = Vec::new();
    for period in [10.0f64, 20.0, 40.0, 80.0] {
        let k = 2.0 * std::f64::consts::PI / period;
        // Inverse of x = X + A sin(kX) by fixed-point iteration (contraction: A·k < 1).
        let def = pat.render_mapped(w, h, 5, |x, y| {
            let mut xr = x;
            for _ in 0..60 {
                xr = x - amp * (k * xr).sin();
            }
            (xr, y)
        });
        let mut c = cfg(subset, 3);
        c.search_px = 4;
        c.min_cc = 0.5;
        c.roi = inset(w, h, subset, 4);
        let field = correlate(&reference, &def, &c).expect("correlate");
        let mut e2 = 0.0;
        let mut n = 0usize;
        for p in valid(&field) {
            e2 += (p.u - amp * (k * p.x).sin()).powi(2) + p.v.powi(2);
            n += 1;
        }
        let rms = (e2 / n.max(1) as f64).sqrt();
        // An affine subset reports the subset mean of u: a box filter of 21 px, response
        // H(k) = (1/21) Σ cos(k t), so the RMS error is A |1 − H(k)| / √2.
        let hk: f64 = (-(subset as i32 / 2)..=(subset as i32 / 2))
            .map(|t| (k * t as f64).cos())
            .sum::<f64>()
            / subset as f64;
        let pred = amp * (1.0 - hk).abs() / 2f64.sqrt();
        let frac = n as f64 / field.points.len() as f64;
        report.push((period, rms, pred, frac));
    }
    eprintln!("sinusoid A = {amp} px, subset {subset}: (period px, RMS error px, box-filter prediction px, valid %)");
    for (p, r, pr, f) in &report {
        eprintln!("  {p:4.0}  {r:.5}  {pr:.5}  {:.1}", 100.0 * f);
    }
    // Every period is resolved as the box-filter model says (including the side lobe that
    // makes P = 10 px slightly better than P = 20 px).
    for (p, r, pr, f) in &report {
        assert!(*f > MIN_VALID_FRACTION, "period {p}: valid {f}");
        assert!(
            (r - pr).abs() < SINE_MODEL_REL_TOL * pr + 0.003,
            "period {p}: RMS {r} vs box filter {pr}"
        );
    }
}

#[test]
fn low_texture_and_decorrelated_regions_are_flagged() {
    let (w, h) = (160, 100);
    let pat = pattern(w, h, 61);
    let other = pattern(w, h, 62);
    let (ut, vt) = (0.4, 0.2);
    let mut reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut def = pat.render_translated(w, h, ut, vt);
    let fresh = other.render_translated(w, h, 0.0, 0.0);
    // A flat 40×40 patch in both frames (x 10..50, y 30..70) …
    for img in [&mut reference, &mut def] {
        for y in 30..70 {
            for x in 10..50 {
                img.data[y * w + x] = 60.0;
            }
        }
    }
    // … and a 40×40 region of the deformed frame that shows an unrelated pattern (x 100..140).
    for y in 30..70 {
        for x in 100..140 {
            def.data[y * w + x] = fresh.data[y * w + x];
        }
    }
    add_noise(&mut reference, 1.0, 7);
    add_noise(&mut def, 1.0, 8);
    let subset = 15usize;
    let field = correlate(&reference, &def, &cfg(subset, 2)).expect("correlate");
    let hs = subset / 2;
    let within = |p: &shockdic::correlation::FieldPoint, x0: usize, x1: usize| {
        let (x, y) = (p.x as usize, p.y as usize);
        x >= x0 + hs && x + hs < x1 && y >= 30 + hs && y + hs < 70
    };
    let clear = |p: &shockdic::correlation::FieldPoint| {
        let (x, y) = (p.x as usize, p.y as usize);
        // Two more pixels for the interpolation kernel's reach.
        let m = hs + 2;
        let far = |a: usize, b: usize| x + m < a || x >= b + m;
        (far(10, 50) && far(100, 140)) || y + m < 30 || y >= 70 + m
    };
    let mut flat = (0, 0);
    let mut decor = (0, 0);
    let mut good = (0, 0);
    for p in &field.points {
        if within(p, 10, 50) {
            flat.0 += 1;
            assert!(
                !p.status.is_valid(),
                "flat patch point ({}, {}) valid",
                p.x,
                p.y
            );
            if p.status == PointStatus::LowTexture {
                flat.1 += 1;
            }
        } else if within(p, 100, 140) {
            decor.0 += 1;
            assert!(
                !p.status.is_valid(),
                "decorrelated point ({}, {}) valid",
                p.x,
                p.y
            );
            if p.status == PointStatus::LowCorrelation {
                decor.1 += 1;
            }
        } else if clear(p) {
            good.0 += 1;
            if p.status.is_valid()
                && (p.u - ut).abs() < CLEAR_TOL_PX
                && (p.v - vt).abs() < CLEAR_TOL_PX
            {
                good.1 += 1;
            }
        }
    }
    eprintln!(
        "flat: {}/{} low_texture; decorrelated: {}/{} low_correlation; clear: {}/{} valid",
        flat.1, flat.0, decor.1, decor.0, good.1, good.0
    );
    for p in field
        .points
        .iter()
        .filter(|p| clear(p) && !p.status.is_valid())
    {
        eprintln!("  clear but {} at ({}, {}) cc {}", p.status, p.x, p.y, p.cc);
    }
    assert!(
        flat.0 > 0 && flat.1 == flat.0,
        "every flat-patch point must be low_texture"
    );
    assert!(decor.0 > 0);
    assert!(good.1 as f64 > MIN_VALID_FRACTION * good.0 as f64);
}

#[test]
fn parallel_equals_serial_bitwise() {
    let (w, h) = (130, 100);
    let pat = pattern(w, h, 71);
    let mut reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut def = pat.render_mapped(w, h, 3, |x, y| (x - 2.3 - 0.004 * x, y + 0.7 + 0.002 * x));
    add_noise(&mut reference, 1.5, 1);
    add_noise(&mut def, 1.5, 2);
    let mut c = cfg(17, 1);
    c.tile_px = 32;
    c.threads = 1;
    let serial = correlate(&reference, &def, &c).expect("serial");
    c.threads = 2;
    let parallel = correlate(&reference, &def, &c).expect("parallel");
    assert_eq!(serial.points.len(), parallel.points.len());
    assert!(serial.valid_count() as f64 > 0.95 * serial.points.len() as f64);
    assert_bitwise_equal(&serial, &parallel);
}

/// Two fields equal bit for bit (NaN of failed points included), point by point.
fn assert_bitwise_equal(a: &shockdic::correlation::Field, b: &shockdic::correlation::Field) {
    let bits = |p: &shockdic::correlation::FieldPoint| {
        [
            p.u,
            p.v,
            p.du_dx,
            p.du_dy,
            p.dv_dx,
            p.dv_dy,
            p.cc,
            p.sigma_u_px,
            p.sigma_v_px,
        ]
        .map(f64::to_bits)
    };
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        assert_eq!(bits(p), bits(q), "at ({}, {})", p.x, p.y);
        assert_eq!((p.status, p.iterations), (q.status, q.iterations));
    }
}

#[test]
fn sequence_is_seeded_from_the_previous_frame() {
    let (w, h) = (110, 90);
    let pat = pattern(w, h, 81);
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    let shifts = [(3.3, 1.1), (6.6, 2.2), (9.9, 3.3)];
    let frames: Vec<Frame> = shifts
        .iter()
        .map(|&(u, v)| pat.render_translated(w, h, u, v))
        .collect();
    let mut c = cfg(21, 4);
    c.roi = Some(Roi {
        x0: 12,
        y0: 12,
        x1: w - 13 - 10,
        y1: h - 13 - 4,
    });
    let fields = correlate_sequence(&reference, &frames, &c).expect("sequence");
    assert_eq!(fields.len(), 3);
    for (f, &(u, v)) in fields.iter().zip(&shifts) {
        assert!(f.valid_count() as f64 > MIN_VALID_FRACTION * f.points.len() as f64);
        for p in valid(f) {
            assert!((p.u - u).abs() < TRANSLATION_TOL_PX && (p.v - v).abs() < TRANSLATION_TOL_PX);
        }
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let a = Frame::zeros(50, 50, 8);
    let b = Frame::zeros(40, 50, 8);
    assert!(correlate(&a, &b, &cfg(21, 1)).is_err());
    assert!(correlate(&a, &a, &cfg(20, 1)).is_err());
    assert!(correlate(&a, &a, &cfg(21, 0)).is_err());
    let mut c = cfg(21, 1);
    c.roi = Some(Roi {
        x0: 0,
        y0: 0,
        x1: 60,
        y1: 10,
    });
    assert!(correlate(&a, &a, &c).is_err());
    c.roi = None;
    c.mask = Some(vec![true; 10]);
    assert!(correlate(&a, &a, &c).is_err());
}

/// Quantisation to 16-bit integers in the TIFF costs < 1/√12 grey level of noise: 0.01 px is
/// several times the resulting random error for a 21 px subset.
const CLI_TOL_PX: f64 = 0.01;

#[test]
fn cli_correlate_writes_the_fixed_format() {
    use assert_cmd::Command;
    let dir = tempfile::tempdir().expect("tempdir");
    let (w, h) = (90, 80);
    let pat = pattern(w, h, 91);
    let (ut, vt) = (2.3, -1.2);
    let ref_path = dir.path().join("ref.tif");
    let def_path = dir.path().join("def.tif");
    let out = dir.path().join("field.csv");
    shockdic::io::write_frame_tiff(&ref_path, &pat.render_translated(w, h, 0.0, 0.0))
        .expect("write ref");
    shockdic::io::write_frame_tiff(&def_path, &pat.render_translated(w, h, ut, vt))
        .expect("write def");
    Command::cargo_bin("shockdic")
        .expect("binary")
        .args(["--quiet", "correlate"])
        .arg(&ref_path)
        .arg(&def_path)
        .args([
            "--subset",
            "21",
            "--step",
            "5",
            "--roi",
            "15,18,60,60",
            "-o",
        ])
        .arg(&out)
        .assert()
        .success();
    let text = std::fs::read_to_string(&out).expect("csv");
    let mut lines = text.lines();
    let header = lines.next().expect("header");
    assert!(header.starts_with("x,y,u,v,cc,"), "header {header}");
    let cols: Vec<&str> = header.split(',').collect();
    let status_col = cols
        .iter()
        .position(|c| *c == "status")
        .expect("status column");
    let mut n = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), cols.len());
        assert_eq!(f[status_col], "converged", "{line}");
        let u: f64 = f[2].parse().expect("u");
        let v: f64 = f[3].parse().expect("v");
        assert!(
            (u - ut).abs() < CLI_TOL_PX && (v - vt).abs() < CLI_TOL_PX,
            "{line}"
        );
        // The unit-suffixed aliases repeat the short columns.
        for (short, long) in [
            ("x", "x_px"),
            ("y", "y_px"),
            ("u", "u_px"),
            ("v", "v_px"),
            ("sigma_u", "sigma_u_px"),
            ("sigma_v", "sigma_v_px"),
        ] {
            let at = |name: &str| cols.iter().position(|c| *c == name).expect(name);
            assert_eq!(f[at(short)], f[at(long)], "{short} / {long}: {line}");
        }
        n += 1;
    }
    // ROI 15..60 × 18..60 at step 5: 10 × 9 points.
    assert_eq!(n, 90);

    // The zero-order shape function through the binary: the translation, no gradients.
    let correlate_cli = |extra: &[&str], out: &std::path::Path| {
        let mut c = Command::cargo_bin("shockdic").expect("binary");
        c.args(["--quiet", "correlate"])
            .arg(&ref_path)
            .arg(&def_path)
            .args(extra)
            .arg("-o")
            .arg(out);
        c.assert()
    };
    let out0 = dir.path().join("field0.csv");
    correlate_cli(
        &[
            "--subset",
            "21",
            "--step",
            "9",
            "--roi",
            "15,18,60,60",
            "--shape",
            "translation",
        ],
        &out0,
    )
    .success();
    let t0 = shockdic::io::Table::read(&out0).expect("csv");
    let (u0, g0) = (
        t0.column_f64("u").expect("u"),
        t0.column_f64("du_dx").expect("g"),
    );
    assert!(!u0.is_empty());
    for (u, g) in u0.iter().zip(&g0) {
        assert!((u - ut).abs() < CLI_TOL_PX, "u {u}");
        assert_eq!(*g, 0.0);
    }
    correlate_cli(&["--shape", "quadratic"], &dir.path().join("q.csv"))
        .code(2)
        .stderr(predicates::str::contains("expected affine or translation"));

    // A deformed frame of another size is bad input: exit code 2 and the file is named.
    let small = dir.path().join("small.tif");
    shockdic::io::write_frame_tiff(&small, &pat.render_translated(60, 50, 0.0, 0.0))
        .expect("write small");
    Command::cargo_bin("shockdic")
        .expect("binary")
        .args(["--quiet", "correlate"])
        .arg(&ref_path)
        .arg(&small)
        .arg("-o")
        .arg(dir.path().join("bad.csv"))
        .assert()
        .code(2)
        .stderr(predicates::str::contains("small.tif"));
}

/// Stereo-like matching: tens of px of disparity plus a perspective distortion. An affine
/// subset cannot follow the homography's curvature exactly; over 21 px its second-order
/// terms here are below 0.005 px.
const STEREO_TOL_PX: f64 = 0.01;

#[test]
fn stereo_disparity_with_perspective_is_matched() {
    let (w, h) = (160, 110);
    let pat = pattern(w, h, 101);
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    // cam1 = homography of cam0: 32 px disparity, slight foreshortening and keystone.
    let hm = [[0.985, 0.01, 32.0], [-0.008, 1.0, 1.5], [6e-5, -2e-5, 1.0]];
    let fwd = move |x: f64, y: f64| {
        let d = hm[2][0] * x + hm[2][1] * y + hm[2][2];
        (
            (hm[0][0] * x + hm[0][1] * y + hm[0][2]) / d,
            (hm[1][0] * x + hm[1][1] * y + hm[1][2]) / d,
        )
    };
    // Inverse homography by Newton on fwd (2×2 finite-difference Jacobian).
    let inv = move |x: f64, y: f64| {
        let (mut a, mut b) = (x - 32.0, y);
        for _ in 0..20 {
            let (fx, fy) = fwd(a, b);
            let e = 1e-6;
            let (ax, ay) = fwd(a + e, b);
            let (bx, by) = fwd(a, b + e);
            let j = [
                [(ax - fx) / e, (bx - fx) / e],
                [(ay - fy) / e, (by - fy) / e],
            ];
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            let (rx, ry) = (x - fx, y - fy);
            a += (j[1][1] * rx - j[0][1] * ry) / det;
            b += (-j[1][0] * rx + j[0][0] * ry) / det;
        }
        (a, b)
    };
    let cam1 = pat.render_mapped(w, h, 4, inv);
    let mut c = cfg(21, 4);
    c.search_px = 40;
    // Centres whose cam1 subset stays in the frame.
    c.roi = Some(Roi {
        x0: 13,
        y0: 15,
        x1: w - 1 - 13 - 36,
        y1: h - 1 - 15,
    });
    let field = correlate(&reference, &cam1, &c).expect("correlate");
    let frac = field.valid_count() as f64 / field.points.len() as f64;
    let mut max_err: f64 = 0.0;
    for p in valid(&field) {
        let (xt, yt) = fwd(p.x, p.y);
        max_err = max_err
            .max((p.x + p.u - xt).abs())
            .max((p.y + p.v - yt).abs());
    }
    eprintln!(
        "stereo: {:.1} % valid, max error {max_err:.5} px",
        100.0 * frac
    );
    assert!(frac > MIN_VALID_FRACTION, "valid {frac}");
    assert!(max_err < STEREO_TOL_PX, "max error {max_err}");
}

/// Subsets whose last unmasked columns sample within the B-spline's reach (~3 px of prefilter
/// ringing) of a foreign pattern.
const MASK_EDGE_TOL_PX: f64 = 0.02;

#[test]
fn masked_pixels_are_left_out() {
    let (w, h) = (100, 80);
    let pat = pattern(w, h, 111);
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut def = pat.render_translated(w, h, 0.6, 0.3);
    // Where the mask excludes the reference (x ≥ 60) the deformed frame shows something else
    // (an unrelated pattern, as debris would), from 3 px on so that the unmasked pixels
    // (warped to x < 60.6) see true texture.
    let debris = pattern(w, h, 112).render_translated(w, h, 0.0, 0.0);
    for y in 0..h {
        for x in 63..w {
            def.data[y * w + x] = debris.data[y * w + x];
        }
    }
    let mut mask = vec![true; w * h];
    for y in 0..h {
        for x in 60..w {
            mask[y * w + x] = false;
        }
    }
    let mut c = cfg(21, 3);
    c.mask = Some(mask);
    let field = correlate(&reference, &def, &c).expect("correlate");
    let mut seen_masked = 0;
    for p in &field.points {
        if p.x >= 60.0 {
            assert_eq!(p.status, PointStatus::Masked, "({}, {})", p.x, p.y);
            seen_masked += 1;
        } else if p.x < 57.0 {
            // For x ≥ 50 the subset reaches into the masked part, but only its unmasked pixels
            // count; without the mask these subsets would match debris.
            assert!(p.status.is_valid(), "({}, {}) {}", p.x, p.y, p.status);
            // Near the edge of the debris the B-spline of the deformed frame mixes both
            // patterns over its ~3 px reach: a looser bound there.
            let tol = if p.x < 47.0 {
                TRANSLATION_TOL_PX
            } else {
                MASK_EDGE_TOL_PX
            };
            assert!(
                (p.u - 0.6).abs() < tol && (p.v - 0.3).abs() < tol,
                "({}, {}) u {} v {}",
                p.x,
                p.y,
                p.u,
                p.v
            );
        }
    }
    assert!(seen_masked > 0);
}

#[test]
fn sequence_motion_may_outgrow_the_search_radius() {
    // 14 px per frame (beyond IC-GN's reach from the previous frame's solution), 42 px in
    // total (beyond ±search_px = 32 around zero): the FFT-CC seeds search around the
    // previous solution.
    let (w, h) = (170, 80);
    let pat = SpecklePattern::new(
        w,
        h,
        &SpeckleConfig {
            seed: 121,
            margin_px: 60.0,
            ..SpeckleConfig::default()
        },
    )
    .expect("pattern");
    let reference = pat.render_translated(w, h, 0.0, 0.0);
    let shifts = [(14.2, 0.5), (28.4, 1.0), (42.6, 1.5)];
    let frames: Vec<Frame> = shifts
        .iter()
        .map(|&(u, v)| pat.render_translated(w, h, u, v))
        .collect();
    let mut c = cfg(21, 4);
    c.roi = Some(Roi {
        x0: 13,
        y0: 13,
        x1: w - 1 - 13 - 44,
        y1: h - 1 - 13 - 2,
    });
    let fields = correlate_sequence(&reference, &frames, &c).expect("sequence");
    for (f, &(u, v)) in fields.iter().zip(&shifts) {
        let frac = f.valid_count() as f64 / f.points.len() as f64;
        assert!(frac > MIN_VALID_FRACTION, "shift {u}: valid {frac}");
        for p in valid(f) {
            assert!((p.u - u).abs() < TRANSLATION_TOL_PX && (p.v - v).abs() < TRANSLATION_TOL_PX);
        }
    }
}

#[test]
fn a_pair_of_frames_correlated_together_equals_each_alone() {
    use shockdic::correlation::{correlate_prepared, correlate_prepared_pair, PreparedReference};
    let (w, h) = (90, 70);
    let pat = pattern(w, h, 77);
    let mut reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut d0 = pat.render_translated(w, h, 0.4, -0.2);
    let mut d1 = pat.render_translated(w, h, -1.3, 0.6);
    add_noise(&mut reference, 1.0, 1);
    add_noise(&mut d0, 1.0, 2);
    add_noise(&mut d1, 1.0, 3);
    let c = cfg(17, 3);
    let prep = PreparedReference::new(&reference, &c).expect("prepare");
    // Previous fields: the reference against itself, and a rough guess for the second.
    let p0 = correlate_prepared(&prep, &reference, &c, None).expect("p0");
    let p1 = correlate_prepared(&prep, &d1, &c, None).expect("p1");
    let alone = [
        correlate_prepared(&prep, &d0, &c, Some(&p0)).expect("alone 0"),
        correlate_prepared(&prep, &d1, &c, Some(&p1)).expect("alone 1"),
    ];
    let pair = correlate_prepared_pair(&prep, [&d0, &d1], &c, [&p0, &p1]).expect("pair");
    for (a, b) in alone.iter().zip(&pair) {
        assert!(
            a.valid_count() > a.points.len() * 3 / 4,
            "{}",
            a.valid_count()
        );
        // The same arithmetic in the same order: bitwise equal.
        assert_bitwise_equal(a, b);
    }
}

/// The noise-relative stop (`convergence_sigma`, default 1) ends IC-GN once an update is within
/// one standard uncertainty of the solution. IC-GN's updates shrink by a factor ρ ≪ 1 per
/// iteration, so what it leaves undone is ≈ ρ σ: against the same field converged to 1e-5 px
/// without the stop, the points move by well under a tenth of their own σ (measured 0.03 σ RMS
/// at 2 % noise), the error against the known translation is unchanged to a per cent, and the
/// work falls by a third. In a noise-free pair the test never triggers: the two runs agree
/// exactly.
#[test]
fn noise_relative_stop_leaves_the_converged_answer_within_the_noise() {
    let (w, h) = (160, 120);
    let (u0, v0) = (0.3, 0.7);
    let pat = pattern(w, h, 31);
    let clean_ref = pat.render_translated(w, h, 0.0, 0.0);
    let clean_def = pat.render_translated(w, h, u0, v0);
    let full = |c: &CorrelationConfig| CorrelationConfig {
        convergence_px: 1e-5,
        convergence_sigma: 0.0,
        ..c.clone()
    };
    let base = cfg(21, 1);
    assert_eq!(base.convergence_sigma, 1.0, "the documented default");

    // 2 % of 255 grey levels in both frames.
    let (mut a, mut b) = (clean_ref.clone(), clean_def.clone());
    add_noise(&mut a, 5.1, 7);
    add_noise(&mut b, 5.1, 8);
    let fast = correlate(&a, &b, &base).expect("correlate");
    let slow = correlate(&a, &b, &full(&base)).expect("correlate");
    let (mut d2, mut s2, mut n) = (0.0, 0.0, 0usize);
    let (mut it_fast, mut it_slow) = (0.0, 0.0);
    let (mut e2_fast, mut e2_slow) = (0.0, 0.0);
    for (p, q) in fast.points.iter().zip(&slow.points) {
        if !(p.status.is_valid() && q.status.is_valid()) {
            continue;
        }
        d2 += (p.u - q.u).powi(2) + (p.v - q.v).powi(2);
        s2 += q.sigma_u_px.powi(2) + q.sigma_v_px.powi(2);
        e2_fast += (p.u - u0).powi(2) + (p.v - v0).powi(2);
        e2_slow += (q.u - u0).powi(2) + (q.v - v0).powi(2);
        it_fast += p.iterations as f64;
        it_slow += q.iterations as f64;
        n += 1;
    }
    assert!(
        n as f64 > MIN_VALID_FRACTION * fast.points.len() as f64,
        "valid {n}"
    );
    let moved = (d2 / s2).sqrt();
    let err_ratio = (e2_fast / e2_slow).sqrt();
    let (it_fast, it_slow) = (it_fast / n as f64, it_slow / n as f64);
    eprintln!(
        "2 % noise: moved {moved:.4} σ RMS, error ratio {err_ratio:.4}, iterations {it_fast:.3} vs {it_slow:.3}"
    );
    assert!(moved < 0.1, "the stop left {moved} σ undone");
    assert!((err_ratio - 1.0).abs() < 0.01, "error ratio {err_ratio}");
    assert!(
        it_fast < 0.75 * it_slow,
        "iterations {it_fast} vs {it_slow}"
    );

    // Noise-free: identical fields.
    let with = correlate(&clean_ref, &clean_def, &cfg(21, 1)).expect("correlate");
    let without = correlate(
        &clean_ref,
        &clean_def,
        &CorrelationConfig {
            convergence_sigma: 0.0,
            ..cfg(21, 1)
        },
    )
    .expect("correlate");
    for (p, q) in with.points.iter().zip(&without.points) {
        assert_eq!(p.status, q.status);
        assert_eq!(p.iterations, q.iterations, "at ({}, {})", p.x, p.y);
        assert!(p.u == q.u || (p.u.is_nan() && q.u.is_nan()));
    }
}
