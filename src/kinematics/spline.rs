//! Cubic smoothing splines in time, with the smoothing parameter chosen by generalised
//! cross-validation, by the noise level, or fixed.
//!
//! For samples `(t_i, y_i)` with weights `w_i`, the smoothing spline `g` minimises
//!
//! ```text
//! Σ w_i (y_i − g(t_i))² + λ ∫ g''(t)² dt
//! ```
//!
//! over all twice-differentiable functions; the minimiser is a natural cubic spline with
//! knots at the samples. `λ` is in the units of `y²·s³` (with `t` in seconds and unit
//! weights): the same `lam` as scipy's `make_smoothing_spline` and R's `smooth.spline`
//! before their own rescaling.
//!
//! ## Algorithm
//! Reinsch's formulation (C. H. Reinsch, *Smoothing by spline functions*, Numer. Math. 10,
//! 177–183, 1967), in the notation of Green & Silverman (*Nonparametric Regression and
//! Generalized Linear Models*, 1994, §2.3): with the tridiagonal `Q` (n × n−2) and `R`
//! (n−2 × n−2) of the knot spacings, the second derivatives `γ` at the interior knots
//! solve the pentadiagonal, symmetric positive-definite system
//!
//! ```text
//! (R + λ Qᵀ W⁻¹ Q) γ = Qᵀ y,        g = y − λ W⁻¹ Q γ,
//! ```
//!
//! factorised by a banded LDLᵀ in O(n). The trace of the hat matrix needed by GCV,
//! `tr A = n − λ tr(B⁻¹ Qᵀ W⁻¹ Q)`, needs only the central five bands of `B⁻¹`, which the
//! recursion of Hutchinson & de Hoog (*Smoothing noisy data with spline functions*,
//! Numer. Math. 47, 99–106, 1985) gives from the same factors in O(n).
//!
//! ## Choosing λ
//! - [`Smoothing::Gcv`] (default): minimise the generalised cross-validation score
//!   `V(λ) = n·Σ w_i r_i² / (n − tr A)²` (Craven & Wahba, *Smoothing noisy data with spline
//!   functions*, Numer. Math. 31, 377–403, 1979).
//! - [`Smoothing::NoiseSigma`]: the noise standard deviation σ is known; minimise the
//!   unbiased risk estimate `U(λ) = Σ w_i r_i²/n − σ² + 2σ² tr A / n` (Craven & Wahba 1979,
//!   Mallows' C_L), which uses σ without the over-smoothing of Reinsch's discrepancy rule.
//! - [`Smoothing::Fixed`]: a given λ.
//!
//! The criterion is scanned on a logarithmic grid covering everything from interpolation to
//! the least-squares line, then refined by golden-section search; [`SplineInfo`] reports the
//! choice and whether it sits at the end of the range.
//!
//! Internally time is mapped to `x = (t − t_0)/T` with `T = t_{n−1} − t_0`, so the numbers are
//! well scaled whatever the time unit; λ is converted back (`λ_t = λ_x T³`).

use crate::error::{Error, Result};

/// How the smoothing parameter is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Smoothing {
    /// Minimise generalised cross-validation (Craven & Wahba 1979).
    Gcv,
    /// Use this λ (units of `y²·s³` with unit weights; see the module docs).
    Fixed(f64),
    /// The noise standard deviation of `y` (in `y`'s units) is known: minimise the unbiased
    /// risk estimate.
    NoiseSigma(f64),
}

/// Configuration of [`smooth`].
#[derive(Debug, Clone, PartialEq)]
pub struct SplineConfig {
    /// How λ is chosen.
    pub smoothing: Smoothing,
    /// Grid points per decade of λ in the scan before the golden-section refinement.
    pub grid_per_decade: usize,
    /// Relative tolerance in log10 λ at which the golden-section refinement stops.
    pub log10_tolerance: f64,
}

impl Default for SplineConfig {
    fn default() -> Self {
        SplineConfig {
            smoothing: Smoothing::Gcv,
            grid_per_decade: 3,
            log10_tolerance: 1e-3,
        }
    }
}

impl SplineConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<()> {
        match self.smoothing {
            Smoothing::Fixed(l) if !(l.is_finite() && l >= 0.0) => {
                return Err(Error::invalid(
                    "smoothing parameter",
                    format!("lambda must be finite and ≥ 0, got {l}"),
                ))
            }
            Smoothing::NoiseSigma(s) if !(s.is_finite() && s > 0.0) => {
                return Err(Error::invalid(
                    "noise sigma",
                    format!("sigma must be finite and > 0, got {s}"),
                ))
            }
            _ => {}
        }
        if self.grid_per_decade == 0 {
            return Err(Error::invalid("grid_per_decade", "must be at least 1"));
        }
        if !(self.log10_tolerance > 0.0 && self.log10_tolerance < 1.0) {
            return Err(Error::invalid("log10_tolerance", "must be in (0, 1)"));
        }
        Ok(())
    }
}

/// What the fit did: the chosen λ and its diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SplineInfo {
    /// The smoothing parameter used, in the time units of the input (`y²·s³` for seconds).
    pub lambda: f64,
    /// Equivalent degrees of freedom `tr A` (2 = straight line, n = interpolation).
    pub edf: f64,
    /// Weighted residual sum of squares `Σ w_i r_i²` (weights normalised to mean 1).
    pub rss: f64,
    /// Value of the criterion that was minimised (GCV or UBRE; NaN for a fixed λ).
    pub criterion: f64,
    /// True when the optimum of the criterion lies at an end of the scanned range
    /// (at the interpolating end this means the data look noise-free; at the other end, a
    /// straight line fits as well as anything).
    pub at_bound: bool,
    /// Number of λ values evaluated (the scan and the search; the scan's factorisations are
    /// shared between records with the same times, see [`SplineWorkspace`]).
    pub evaluations: usize,
}

/// Buffers reused between fits, so that smoothing thousands of records allocates nothing
/// per record once the workspace has grown to the record length. It also keeps the λ scan's
/// factorisations (which depend on the times and weights, not on the values): records with
/// the same times and weights, fitted through one workspace, share them, with results
/// identical to a fresh workspace's.
#[derive(Debug, Default, Clone)]
pub struct SplineWorkspace {
    x: Vec<f64>,
    h: Vec<f64>,
    w: Vec<f64>,
    qa: Vec<f64>,
    qb: Vec<f64>,
    qc: Vec<f64>,
    r0: Vec<f64>,
    r1: Vec<f64>,
    m0: Vec<f64>,
    m1: Vec<f64>,
    m2: Vec<f64>,
    qty: Vec<f64>,
    d: Vec<f64>,
    l1: Vec<f64>,
    l2: Vec<f64>,
    u: Vec<f64>,
    gamma: Vec<f64>,
    g: Vec<f64>,
    scan: ScanCache,
    /// Scratch of [`smooth_many_into`]: per scan point, each record's `Σ w r²`, and the
    /// records' `Qᵀy`, forward and backward substitutions, interleaved.
    grid_rss: Vec<f64>,
    /// The times and weights `setup` last prepared for (`setup_w` empty: no weights).
    setup_t: Vec<f64>,
    setup_w: Vec<f64>,
    qty_many: Vec<f64>,
    u_many: Vec<f64>,
    gamma_many: Vec<f64>,
    d_many: Vec<f64>,
    l1_many: Vec<f64>,
    l2_many: Vec<f64>,
}

/// The λ scan's factorisations and traces, which depend on the times, the weights and the
/// grid but not on `y`: records sharing their times (every point of a field over the same
/// frames) reuse them, and each scan point then costs one banded solve. The results are
/// bit for bit those of factorising afresh (the same operations on the same numbers).
#[derive(Debug, Default, Clone)]
struct ScanCache {
    /// The scaled knot spacings, the normalised weights and the grid density it was built
    /// for; empty when there is nothing cached.
    h: Vec<f64>,
    w: Vec<f64>,
    grid_per_decade: usize,
    /// Per scan point that factorised: `d`, `l1`, `l2` (m values each, in that order).
    factors: Vec<f64>,
    /// Per scan point that factorised: `tr A`, and the scaled λ.
    edf: Vec<f64>,
    lx: Vec<f64>,
    /// λ values tried: the points that factorised, plus one if the scan ended at a failure.
    attempts: usize,
}

impl ScanCache {
    fn matches(&self, h: &[f64], w: &[f64], grid_per_decade: usize) -> bool {
        !self.h.is_empty() && self.grid_per_decade == grid_per_decade && self.h == h && self.w == w
    }
}

impl SplineWorkspace {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }
}

/// A fitted smoothing spline: values and second derivatives at the knots, which define the
/// natural cubic spline completely.
#[derive(Debug, Clone, PartialEq)]
pub struct SplineFit {
    /// Knot times (the input times).
    pub t: Vec<f64>,
    /// Smoothed values at the knots.
    pub value: Vec<f64>,
    /// Second derivative with respect to `t` at the knots (zero at both ends).
    pub second: Vec<f64>,
    /// Diagnostics of the fit.
    pub info: SplineInfo,
}

impl SplineFit {
    /// First time derivative of the natural cubic spline at any `t`: the cubic piece of the
    /// knot interval holding `t`, and the end slopes continued linearly outside the knots
    /// (a natural spline is straight beyond its ends).
    pub fn rate_at(&self, t: f64) -> f64 {
        let n = self.t.len();
        let i = match self.t.partition_point(|&k| k <= t) {
            0 => 0,
            k if k >= n => n - 2,
            k => k - 1,
        };
        let (t0, t1) = (self.t[i], self.t[i + 1]);
        let h = t1 - t0;
        let (a0, a1) = (self.value[i], self.value[i + 1]);
        let (m0, m1) = (self.second[i], self.second[i + 1]);
        let x = (t - t0).clamp(0.0, h);
        let base = (a1 - a0) / h - h * (2.0 * m0 + m1) / 6.0;
        // Clamping x continues the end knots' slopes outside (second derivative 0 there).
        base + m0 * x + (m1 - m0) * x * x / (2.0 * h)
    }
}

/// Smooth `y(t)` and return the spline (allocating convenience wrapper around
/// [`smooth_into`]).
pub fn smooth(
    t: &[f64],
    y: &[f64],
    weights: Option<&[f64]>,
    cfg: &SplineConfig,
) -> Result<SplineFit> {
    let n = t.len();
    let mut ws = SplineWorkspace::new();
    let mut value = vec![0.0; n];
    let mut rate = vec![0.0; n];
    let info = smooth_into(t, y, weights, cfg, &mut ws, &mut value, &mut rate)?;
    let tscale = t[n - 1] - t[0];
    let mut second = vec![0.0; n];
    for (s, gm) in second[1..n - 1].iter_mut().zip(&ws.gamma) {
        *s = gm / (tscale * tscale);
    }
    Ok(SplineFit {
        t: t.to_vec(),
        value,
        second,
        info,
    })
}

/// Smooth `y(t)` into caller-provided buffers: the smoothed value and its first time
/// derivative (analytic, from the cubic pieces) at every input time.
///
/// `weights` (optional, all > 0) are relative inverse variances; they are normalised to mean
/// one. Times must be finite and strictly increasing, values finite, n ≥ 3.
pub fn smooth_into(
    t: &[f64],
    y: &[f64],
    weights: Option<&[f64]>,
    cfg: &SplineConfig,
    ws: &mut SplineWorkspace,
    value: &mut [f64],
    rate: &mut [f64],
) -> Result<SplineInfo> {
    let n = t.len();
    match prepare(t, y, weights, cfg, ws, value, rate, None)? {
        Prepared::Fixed(info) => {
            write_rates(ws, n, value, rate);
            Ok(info)
        }
        Prepared::Search(mut s) => {
            while let Some(u) = s.brent.next()? {
                let (rss, edf) = evaluate(ws, y, 10f64.powf(u), true)?;
                s.evals += 1;
                s.brent.update(u, score(s.sigma2, n, rss, edf));
            }
            finish(ws, t, y, weights, s, value, rate)
        }
    }
}

/// Smooth `R` records that share their times and weights (the three displacement components
/// of one point), each with its own configuration, into `values[r]` and `rates[r]`. The
/// results are bit for bit those of `R` calls of [`smooth_into`]: the records' λ scans and
/// Brent searches run side by side (independent recursions interleaved, the same operations
/// on the same numbers per record), which is faster. The records must share
/// `grid_per_decade` and choose λ by a criterion; otherwise they are fitted one by one.
#[allow(clippy::too_many_arguments)]
pub fn smooth_many_into<const R: usize>(
    t: &[f64],
    ys: [&[f64]; R],
    weights: Option<&[f64]>,
    cfgs: [&SplineConfig; R],
    ws: &mut SplineWorkspace,
    values: [&mut [f64]; R],
    rates: [&mut [f64]; R],
) -> [Result<SplineInfo>; R] {
    let shared = R > 1
        && cfgs.iter().all(|c| {
            !matches!(c.smoothing, Smoothing::Fixed(_))
                && c.grid_per_decade == cfgs[0].grid_per_decade
                && c.validate().is_ok()
        })
        && ys.iter().all(|y| check_record(t, y, weights).is_ok())
        && grid_residuals(t, ys, weights, cfgs[0].grid_per_decade, ws).is_ok();
    let mut values = values;
    let mut rates = rates;
    if !shared {
        return std::array::from_fn(|r| {
            smooth_into(t, ys[r], weights, cfgs[r], ws, values[r], rates[r])
        });
    }
    let n = t.len();
    let mut out: [Option<Result<SplineInfo>>; R] = std::array::from_fn(|_| None);
    let mut searches: [Option<Search>; R] = std::array::from_fn(|_| None);
    for r in 0..R {
        match prepare(
            t,
            ys[r],
            weights,
            cfgs[r],
            ws,
            values[r],
            rates[r],
            Some((r, R)),
        ) {
            Ok(Prepared::Search(s)) => searches[r] = Some(s),
            Ok(Prepared::Fixed(_)) => {
                out[r] = Some(Err(Error::invalid(
                    "smoothing",
                    "fixed λ in a shared search",
                )))
            }
            Err(e) => out[r] = Some(Err(e)),
        }
    }
    // The Brent searches in lockstep: each round evaluates every unfinished record's next λ.
    loop {
        let mut next: [Option<f64>; R] = [None; R];
        for r in 0..R {
            if let Some(s) = searches[r].as_mut() {
                match s.brent.next() {
                    Ok(Some(u)) => next[r] = Some(u),
                    Ok(None) => {}
                    Err(e) => {
                        out[r] = Some(Err(e));
                        searches[r] = None;
                    }
                }
            }
        }
        let Some(any) = next.iter().flatten().next().copied() else {
            break;
        };
        // Records already done ride along at another record's λ; their numbers are dropped.
        let lx: [f64; R] = std::array::from_fn(|r| 10f64.powf(next[r].unwrap_or(any)));
        let res = evaluate_lanes(ws, ys, lx);
        for (r, res) in res.into_iter().enumerate() {
            if let (Some(u), Some(s)) = (next[r], searches[r].as_mut()) {
                match res {
                    Ok((rss, edf)) => {
                        s.evals += 1;
                        s.brent.update(u, score(s.sigma2, n, rss, edf));
                    }
                    Err(e) => {
                        out[r] = Some(Err(e));
                        searches[r] = None;
                    }
                }
            }
        }
    }
    for r in 0..R {
        if let Some(s) = searches[r].take() {
            out[r] = Some(finish(ws, t, ys[r], weights, s, values[r], rates[r]));
        }
    }
    out.map(|o| o.unwrap_or_else(|| Err(Error::invalid("smoothing", "record not fitted"))))
}

/// Fill `ws.grid_rss` with every record's residual sum at every scan point (`R` per point)
/// and `ws.qty_many` with the records' `Qᵀy`, building the scan if needed.
fn grid_residuals<const R: usize>(
    t: &[f64],
    ys: [&[f64]; R],
    weights: Option<&[f64]>,
    grid_per_decade: usize,
    ws: &mut SplineWorkspace,
) -> Result<()> {
    let n = t.len();
    let m = n - 2;
    setup(ws, t, ys[0], weights);
    let (lo, hi, steps) = scan_range(ws, n, grid_per_decade);
    if !ws.scan.matches(&ws.h, &ws.w, grid_per_decade) {
        let grid_ll = |k: usize| lo + (hi - lo) * k as f64 / steps as f64;
        build_scan(ws, steps, grid_ll, grid_per_decade)?;
    }
    let SplineWorkspace {
        qa,
        qb,
        qc,
        w,
        scan,
        grid_rss,
        qty_many,
        u_many,
        gamma_many,
        ..
    } = ws;
    for v in [&mut *qty_many, &mut *u_many, &mut *gamma_many] {
        v.clear();
        v.resize(m * R, 0.0);
    }
    for j in 0..m {
        for (r, y) in ys.iter().enumerate() {
            qty_many[j * R + r] = qa[j] * y[j] + qb[j] * y[j + 1] + qc[j] * y[j + 2];
        }
    }
    grid_rss.clear();
    let q = QParts { qa, qb, qc, w };
    for (k, &lx) in scan.lx.iter().enumerate() {
        let f = &scan.factors[3 * m * k..3 * m * (k + 1)];
        let fac = Factors {
            d: &f[..m],
            l1: &f[m..2 * m],
            l2: &f[2 * m..],
        };
        let rss = solve_lanes::<R, true>(&q, &fac, qty_many, ys, [lx; R], u_many, gamma_many);
        grid_rss.extend_from_slice(&rss);
    }
    Ok(())
}

/// The λ scan's range in log10 of the scaled λ and its number of steps: from well inside
/// interpolation (10⁻⁴ of the λ at which data fidelity and roughness weigh alike) to well
/// beyond the straight line.
fn scan_range(ws: &SplineWorkspace, n: usize, grid_per_decade: usize) -> (f64, f64, usize) {
    let m = n - 2;
    let tr_r: f64 = ws.r0[..m].iter().sum();
    let tr_m: f64 = ws.m0[..m].iter().sum();
    let lam_star = tr_r / tr_m;
    let lo = (lam_star * 1e-4).log10();
    let hi = (10.0 * n as f64).log10().max(lo + 2.0);
    let steps = ((hi - lo) * grid_per_decade as f64).ceil() as usize;
    (lo, hi, steps)
}

/// The criterion: GCV `n·Σ w r² / (n − tr A)²`, or with a known σ the unbiased risk
/// `Σ w r²/n − σ² + 2σ² tr A / n`.
fn score(sigma2: Option<f64>, n: usize, rss: f64, edf: f64) -> f64 {
    let nf = n as f64;
    match sigma2 {
        None => {
            let dof = nf - edf;
            if dof <= 1e-9 * nf {
                f64::INFINITY
            } else {
                nf * rss / (dof * dof)
            }
        }
        Some(s2) => rss / nf - s2 + 2.0 * s2 * edf / nf,
    }
}

/// A record after its checks and the λ scan: a fixed λ already solved, or the bracket for
/// Brent's refinement.
enum Prepared {
    Fixed(SplineInfo),
    Search(Search),
}

/// One record's λ search between its scan and its final solve.
struct Search {
    brent: Brent,
    sigma2: Option<f64>,
    evals: usize,
    at_bound: bool,
    tscale: f64,
}

/// Brent's minimisation (parabolic steps with a golden-section fallback; R. P. Brent,
/// "Algorithms for Minimization without Derivatives", 1973, ch. 5) in log10 λ, as a state
/// machine: [`Brent::next`] proposes the abscissa to evaluate, [`Brent::update`] takes its
/// score.
struct Brent {
    a: f64,
    b: f64,
    x: f64,
    w: f64,
    v: f64,
    fx: f64,
    fw: f64,
    fv: f64,
    d: f64,
    e: f64,
    tol1: f64,
    tol2: f64,
    iterations: usize,
}

impl Brent {
    /// Search `[a, b]` from `x`, whose score `fx` is known, to `log10_tolerance`.
    fn new(a: f64, b: f64, x: f64, fx: f64, log10_tolerance: f64) -> Self {
        let tol1 = 0.5 * log10_tolerance;
        Brent {
            a,
            b,
            x,
            w: x,
            v: x,
            fx,
            fw: fx,
            fv: fx,
            d: 0.0,
            e: 0.0,
            tol1,
            tol2: 2.0 * tol1,
            iterations: 0,
        }
    }

    /// The next abscissa to evaluate, or `None` once the bracket is within the tolerance.
    fn next(&mut self) -> Result<Option<f64>> {
        const CGOLD: f64 = 0.381_966_011_250_105_1;
        let (a, b, x, tol1, tol2) = (self.a, self.b, self.x, self.tol1, self.tol2);
        let xm = 0.5 * (a + b);
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            return Ok(None);
        }
        self.iterations += 1;
        if self.iterations > 200 {
            return Err(Error::NotConverged {
                solver: "Brent search for the smoothing parameter".into(),
                iterations: self.iterations,
                detail: format!("bracket still {:.3e} decades wide", b - a),
            });
        }
        let golden = |x: f64| if x >= xm { a - x } else { b - x };
        let (w, v, fx, fw, fv) = (self.w, self.v, self.fx, self.fw, self.fv);
        if self.e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let etemp = self.e;
            self.e = self.d;
            if p.abs() >= (0.5 * q * etemp).abs() || p <= q * (a - x) || p >= q * (b - x) {
                self.e = golden(x);
                self.d = CGOLD * self.e;
            } else {
                self.d = p / q;
                let u = x + self.d;
                if u - a < tol2 || b - u < tol2 {
                    self.d = tol1.copysign(xm - x);
                }
            }
        } else {
            self.e = golden(x);
            self.d = CGOLD * self.e;
        }
        let d = self.d;
        Ok(Some(if d.abs() >= tol1 {
            x + d
        } else {
            x + tol1.copysign(d)
        }))
    }

    /// Take the score `fu` of the abscissa `u` that [`Brent::next`] proposed.
    fn update(&mut self, u: f64, fu: f64) {
        let x = self.x;
        if fu <= self.fx {
            if u >= x {
                self.a = x;
            } else {
                self.b = x;
            }
            (self.v, self.fv) = (self.w, self.fw);
            (self.w, self.fw) = (x, self.fx);
            (self.x, self.fx) = (u, fu);
        } else {
            if u < x {
                self.a = u;
            } else {
                self.b = u;
            }
            if fu <= self.fw || self.w == x {
                (self.v, self.fv) = (self.w, self.fw);
                (self.w, self.fw) = (u, fu);
            } else if fu <= self.fv || self.v == x || self.v == self.w {
                (self.v, self.fv) = (u, fu);
            }
        }
    }
}

/// Check one record, set the workspace up for it and, for a fixed λ, solve; for a criterion,
/// scan λ (the scan's residual sums taken from lane `lane.0` of the `lane.1` records in
/// `ws.grid_rss` when [`grid_residuals`] filled it for these times) and return the bracket.
#[allow(clippy::too_many_arguments)]
fn prepare(
    t: &[f64],
    y: &[f64],
    weights: Option<&[f64]>,
    cfg: &SplineConfig,
    ws: &mut SplineWorkspace,
    value: &mut [f64],
    rate: &mut [f64],
    lane: Option<(usize, usize)>,
) -> Result<Prepared> {
    cfg.validate()?;
    let n = t.len();
    check_record(t, y, weights)?;
    if value.len() != n || rate.len() != n {
        return Err(Error::invalid(
            "output buffers",
            format!("need length {n}, got {} and {}", value.len(), rate.len()),
        ));
    }
    let tscale = t[n - 1] - t[0];
    setup(ws, t, y, weights);
    let m = n - 2;

    // λ in scaled time: λ_x = λ_t / T³.
    let sigma2 = match cfg.smoothing {
        Smoothing::Fixed(lambda) => {
            let lx = lambda / tscale.powi(3);
            let (rss, edf) = evaluate(ws, y, lx, false)?;
            return Ok(Prepared::Fixed(SplineInfo {
                lambda,
                edf,
                rss,
                criterion: f64::NAN,
                at_bound: false,
                evaluations: 1,
            }));
        }
        Smoothing::Gcv => None,
        Smoothing::NoiseSigma(s) => Some(s * s),
    };
    let (lo, hi, steps) = scan_range(ws, n, cfg.grid_per_decade);
    let mut best = (f64::INFINITY, 0usize, lo);
    let grid_ll = |k: usize| lo + (hi - lo) * k as f64 / steps as f64;
    let mut lane = lane;
    if !ws.scan.matches(&ws.h, &ws.w, cfg.grid_per_decade) {
        build_scan(ws, steps, grid_ll, cfg.grid_per_decade)?;
        lane = None;
    }
    let evals = ws.scan.attempts;
    let done = ws.scan.edf.len();
    if lane.is_some_and(|(r, lanes)| r >= lanes || ws.grid_rss.len() != done * lanes) {
        lane = None;
    }
    for k in 0..done {
        let rss = match lane {
            Some((r, lanes)) => ws.grid_rss[k * lanes + r],
            None => {
                let lx = ws.scan.lx[k];
                let f = &ws.scan.factors[3 * m * k..3 * m * (k + 1)];
                ws.d.copy_from_slice(&f[..m]);
                ws.l1.copy_from_slice(&f[m..2 * m]);
                ws.l2.copy_from_slice(&f[2 * m..]);
                solve(ws, y, lx)
            }
        };
        let v = score(sigma2, n, rss, ws.scan.edf[k]);
        if v < best.0 {
            best = (v, k, grid_ll(k));
        }
    }
    let last = done - 1;
    let hi = lo + (hi - lo) * last as f64 / steps as f64;
    let dl = (hi - lo) / last.max(1) as f64;
    let at_bound = best.1 == 0 || best.1 == last;
    // Brent on the bracket around the best grid point, whose score is already known.
    let (a, b) = ((best.2 - dl).max(lo), (best.2 + dl).min(hi));
    Ok(Prepared::Search(Search {
        brent: Brent::new(a, b, best.2, best.0, cfg.log10_tolerance),
        sigma2,
        evals,
        at_bound,
        tscale,
    }))
}

/// The final solve at the λ the search chose, and the values and rates.
fn finish(
    ws: &mut SplineWorkspace,
    t: &[f64],
    y: &[f64],
    weights: Option<&[f64]>,
    s: Search,
    value: &mut [f64],
    rate: &mut [f64],
) -> Result<SplineInfo> {
    let n = t.len();
    // Qᵀy of this record (another record's may be in the workspace).
    setup(ws, t, y, weights);
    let ll = s.brent.x;
    let (rss, edf) = evaluate(ws, y, 10f64.powf(ll), true)?;
    let info = SplineInfo {
        lambda: 10f64.powf(ll) * s.tscale.powi(3),
        edf,
        rss,
        criterion: score(s.sigma2, n, rss, edf),
        at_bound: s.at_bound,
        evaluations: s.evals + 1,
    };
    write_rates(ws, n, value, rate);
    Ok(info)
}

/// Values and analytic first derivatives of the cubic pieces at the knots, from the last
/// solve in `ws`.
fn write_rates(ws: &SplineWorkspace, n: usize, value: &mut [f64], rate: &mut [f64]) {
    let tscale = ws.setup_t[n - 1] - ws.setup_t[0];
    let h = &ws.h;
    let g = &ws.g;
    let gam = |i: usize| -> f64 {
        if i == 0 || i == n - 1 {
            0.0
        } else {
            ws.gamma[i - 1]
        }
    };
    for i in 0..n {
        value[i] = g[i];
        let dx = if i < n - 1 {
            (g[i + 1] - g[i]) / h[i] - h[i] * (2.0 * gam(i) + gam(i + 1)) / 6.0
        } else {
            (g[n - 1] - g[n - 2]) / h[n - 2] + h[n - 2] * (gam(n - 2) + 2.0 * gam(n - 1)) / 6.0
        };
        rate[i] = dx / tscale;
    }
}

fn check_record(t: &[f64], y: &[f64], weights: Option<&[f64]>) -> Result<()> {
    let n = t.len();
    if y.len() != n {
        return Err(Error::invalid(
            "record",
            format!("{n} times but {} values", y.len()),
        ));
    }
    if n < 3 {
        return Err(Error::invalid(
            "record",
            format!("a smoothing spline needs at least 3 samples, got {n}"),
        ));
    }
    for (i, (&ti, &yi)) in t.iter().zip(y).enumerate() {
        if !ti.is_finite() {
            return Err(Error::invalid(
                "time",
                format!("sample {i}: t = {ti} is not finite"),
            ));
        }
        if !yi.is_finite() {
            return Err(Error::invalid(
                "value",
                format!("sample {i} (t = {ti}): value is {yi}"),
            ));
        }
        if i > 0 {
            let tp = t[i - 1];
            if ti == tp {
                return Err(Error::invalid(
                    "time",
                    format!("samples {} and {i}: repeated time t = {ti}", i - 1),
                ));
            }
            if ti < tp {
                return Err(Error::invalid(
                    "time",
                    format!(
                        "samples {} and {i}: time decreases ({tp} then {ti}); times must increase",
                        i - 1
                    ),
                ));
            }
        }
    }
    if let Some(w) = weights {
        if w.len() != n {
            return Err(Error::invalid(
                "weights",
                format!("{n} samples but {} weights", w.len()),
            ));
        }
        if let Some((i, wi)) = w
            .iter()
            .enumerate()
            .find(|(_, w)| !(w.is_finite() && **w > 0.0))
        {
            return Err(Error::invalid(
                "weights",
                format!("weight {i} is {wi}; weights must be finite and > 0"),
            ));
        }
    }
    Ok(())
}

/// Fill the λ-independent parts: scaled knots, Q, R, M = QᵀW⁻¹Q and Qᵀy.
fn setup(ws: &mut SplineWorkspace, t: &[f64], y: &[f64], weights: Option<&[f64]>) {
    let n = t.len();
    let m = n - 2;
    // The same times and weights as the last record: only Qᵀy changes.
    if !ws.setup_t.is_empty() && ws.setup_t == t && ws.setup_w == weights.unwrap_or(&[]) {
        for j in 0..m {
            ws.qty[j] = ws.qa[j] * y[j] + ws.qb[j] * y[j + 1] + ws.qc[j] * y[j + 2];
        }
        return;
    }
    ws.setup_t.clear();
    ws.setup_t.extend_from_slice(t);
    ws.setup_w.clear();
    ws.setup_w.extend_from_slice(weights.unwrap_or(&[]));
    let t0 = t[0];
    let tscale = t[n - 1] - t0;
    let resize = |v: &mut Vec<f64>, k: usize| {
        v.clear();
        v.resize(k, 0.0);
    };
    for v in [&mut ws.x, &mut ws.w, &mut ws.g] {
        resize(v, n);
    }
    resize(&mut ws.h, n - 1);
    for v in [
        &mut ws.qa,
        &mut ws.qb,
        &mut ws.qc,
        &mut ws.r0,
        &mut ws.r1,
        &mut ws.m0,
        &mut ws.m1,
        &mut ws.m2,
        &mut ws.qty,
        &mut ws.d,
        &mut ws.l1,
        &mut ws.l2,
        &mut ws.u,
        &mut ws.gamma,
    ] {
        resize(v, m);
    }
    for (xi, ti) in ws.x.iter_mut().zip(t) {
        *xi = (ti - t0) / tscale;
    }
    // Differences of the original times keep full relative precision for uneven steps.
    for i in 0..n - 1 {
        ws.h[i] = (t[i + 1] - t[i]) / tscale;
    }
    match weights {
        Some(w) => {
            let mean = w.iter().sum::<f64>() / n as f64;
            for (a, b) in ws.w.iter_mut().zip(w) {
                *a = b / mean;
            }
        }
        None => ws.w.iter_mut().for_each(|a| *a = 1.0),
    }
    let h = &ws.h;
    for j in 0..m {
        ws.qa[j] = 1.0 / h[j];
        ws.qb[j] = -1.0 / h[j] - 1.0 / h[j + 1];
        ws.qc[j] = 1.0 / h[j + 1];
        ws.r0[j] = (h[j] + h[j + 1]) / 3.0;
        ws.r1[j] = if j + 1 < m { h[j + 1] / 6.0 } else { 0.0 };
        ws.qty[j] = ws.qa[j] * y[j] + ws.qb[j] * y[j + 1] + ws.qc[j] * y[j + 2];
    }
    let w = &ws.w;
    for j in 0..m {
        ws.m0[j] =
            ws.qa[j].powi(2) / w[j] + ws.qb[j].powi(2) / w[j + 1] + ws.qc[j].powi(2) / w[j + 2];
        ws.m1[j] = if j + 1 < m {
            ws.qb[j] * ws.qa[j + 1] / w[j + 1] + ws.qc[j] * ws.qb[j + 1] / w[j + 2]
        } else {
            0.0
        };
        ws.m2[j] = if j + 2 < m {
            ws.qc[j] * ws.qa[j + 2] / w[j + 2]
        } else {
            0.0
        };
    }
}

/// Factorise `B = R + λM` at every point of the λ scan (`grid_ll(k)`, k = 0 … steps, log10 of
/// the scaled λ) and keep the factors and traces in `ws.scan`. At very large λ the
/// pentadiagonal system inherits the n⁴ condition number of the fourth-difference operator
/// and the factorisation can lose positive definiteness in floating point (seen for
/// n ≳ 10⁵); such λ are far past any useful smoothing for records that long: they end the
/// scan. A failure at the first point is an error.
fn build_scan(
    ws: &mut SplineWorkspace,
    steps: usize,
    grid_ll: impl Fn(usize) -> f64,
    grid_per_decade: usize,
) -> Result<()> {
    let m = ws.d.len();
    let n = m + 2;
    let mut scan = std::mem::take(&mut ws.scan);
    scan.h.clear();
    scan.factors.clear();
    scan.edf.clear();
    scan.lx.clear();
    scan.attempts = 0;
    for k in 0..=steps {
        let lx = 10f64.powf(grid_ll(k));
        scan.attempts += 1;
        match factorise(ws, lx) {
            Ok(()) => {}
            Err(e) if k == 0 => {
                ws.scan = scan;
                return Err(e);
            }
            Err(_) => break,
        }
        scan.factors.extend_from_slice(&ws.d);
        scan.factors.extend_from_slice(&ws.l1);
        scan.factors.extend_from_slice(&ws.l2);
        scan.edf.push(trace(ws, n, lx));
        scan.lx.push(lx);
    }
    scan.h.extend_from_slice(&ws.h);
    scan.w.clear();
    scan.w.extend_from_slice(&ws.w);
    scan.grid_per_decade = grid_per_decade;
    ws.scan = scan;
    Ok(())
}

/// Factorise `B = R + λM`, solve for γ and g, and return `(Σ w r², tr A)`; the trace only
/// when `want_trace` (otherwise NaN).
fn evaluate(ws: &mut SplineWorkspace, y: &[f64], lx: f64, want_trace: bool) -> Result<(f64, f64)> {
    factorise(ws, lx)?;
    let rss = solve(ws, y, lx);
    let edf = if want_trace {
        trace(ws, y.len(), lx)
    } else {
        f64::NAN
    };
    Ok((rss, edf))
}

/// `R` records' [`evaluate`] (with the trace) at their own λ, side by side: the factors,
/// substitutions and traces of the records interleaved in `ws`'s lane buffers, with
/// `ws.qty_many` holding the records' `Qᵀy`.
fn evaluate_lanes<const R: usize>(
    ws: &mut SplineWorkspace,
    ys: [&[f64]; R],
    lx: [f64; R],
) -> [Result<(f64, f64)>; R] {
    let m = ws.d.len();
    let n = m + 2;
    let SplineWorkspace {
        qa,
        qb,
        qc,
        w,
        r0,
        r1,
        m0,
        m1,
        m2,
        qty_many,
        u_many,
        gamma_many,
        d_many,
        l1_many,
        l2_many,
        ..
    } = ws;
    for v in [&mut *d_many, &mut *l1_many, &mut *l2_many] {
        v.clear();
        v.resize(m * R, 0.0);
    }
    let bands = Bands { r0, r1, m0, m1, m2 };
    let failed = factorise_lanes::<R>(&bands, lx, d_many, l1_many, l2_many);
    let fac = Factors {
        d: d_many,
        l1: l1_many,
        l2: l2_many,
    };
    let q = QParts { qa, qb, qc, w };
    let rss = solve_lanes::<R, false>(&q, &fac, qty_many, ys, lx, u_many, gamma_many);
    let tr = trace_lanes::<R>(&bands, &fac, n, lx);
    std::array::from_fn(|r| match failed[r] {
        Some((i, d)) => Err(pivot_error(i, d, lx[r])),
        None => Ok((rss[r], tr[r])),
    })
}

/// The bands of `R` and `M = QᵀW⁻¹Q`.
struct Bands<'a> {
    r0: &'a [f64],
    r1: &'a [f64],
    m0: &'a [f64],
    m1: &'a [f64],
    m2: &'a [f64],
}

/// `Q`'s three diagonals and the normalised weights.
struct QParts<'a> {
    qa: &'a [f64],
    qb: &'a [f64],
    qc: &'a [f64],
    w: &'a [f64],
}

/// The banded LDLᵀ factors, one record's or `R` records' interleaved.
struct Factors<'a> {
    d: &'a [f64],
    l1: &'a [f64],
    l2: &'a [f64],
}

fn pivot_error(i: usize, d: f64, lx: f64) -> Error {
    Error::NotConverged {
        solver: "banded Cholesky factorisation of the smoothing-spline system".into(),
        iterations: i,
        detail: format!("pivot {d:e} at row {i} for lambda {lx:e} (scaled): the system is not positive definite in floating point"),
    }
}

// The one-record kernels below and the `_lanes` kernels further down do the same operations
// in the same order (the tests compare them bit for bit); the one-record ones stay separate
// because the generic ones, instantiated for one lane, ran 30 % slower.
/// Banded LDLᵀ of `B = R + λM` into `ws.d`, `ws.l1`, `ws.l2`.
fn factorise(ws: &mut SplineWorkspace, lx: f64) -> Result<()> {
    let m = ws.d.len();
    // Banded LDLᵀ of the pentadiagonal B.
    for i in 0..m {
        let b0 = ws.r0[i] + lx * ws.m0[i];
        let b1 = if i + 1 < m {
            ws.r1[i] + lx * ws.m1[i]
        } else {
            0.0
        };
        let b2 = if i + 2 < m { lx * ws.m2[i] } else { 0.0 };
        let mut d = b0;
        if i >= 1 {
            d -= ws.l1[i - 1] * ws.l1[i - 1] * ws.d[i - 1];
        }
        if i >= 2 {
            d -= ws.l2[i - 2] * ws.l2[i - 2] * ws.d[i - 2];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(pivot_error(i, d, lx));
        }
        ws.d[i] = d;
        let mut l1 = b1;
        if i >= 1 {
            l1 -= ws.l2[i - 1] * ws.l1[i - 1] * ws.d[i - 1];
        }
        ws.l1[i] = l1 / d;
        ws.l2[i] = b2 / d;
    }
    Ok(())
}

/// Banded LDLᵀ of `R` systems `B = R + λ_r M` (interleaved: row `i` of record `r` at
/// `i·R + r`); per record, the first row whose pivot is not positive and finite, if any.
/// A record's numbers after its failure are meaningless; the others go on.
fn factorise_lanes<const R: usize>(
    bands: &Bands<'_>,
    lx: [f64; R],
    dv: &mut [f64],
    l1v: &mut [f64],
    l2v: &mut [f64],
) -> [Option<(usize, f64)>; R] {
    let m = bands.r0.len().min(dv.len() / R);
    let mut failed = [None; R];
    for i in 0..m {
        for r in 0..R {
            let lx = lx[r];
            let at = |k: usize| k * R + r;
            let b0 = bands.r0[i] + lx * bands.m0[i];
            let b1 = if i + 1 < m {
                bands.r1[i] + lx * bands.m1[i]
            } else {
                0.0
            };
            let b2 = if i + 2 < m { lx * bands.m2[i] } else { 0.0 };
            let mut d = b0;
            if i >= 1 {
                d -= l1v[at(i - 1)] * l1v[at(i - 1)] * dv[at(i - 1)];
            }
            if i >= 2 {
                d -= l2v[at(i - 2)] * l2v[at(i - 2)] * dv[at(i - 2)];
            }
            if !(d > 0.0 && d.is_finite()) && failed[r].is_none() {
                failed[r] = Some((i, d));
            }
            dv[at(i)] = d;
            let mut l1 = b1;
            if i >= 1 {
                l1 -= l2v[at(i - 1)] * l1v[at(i - 1)] * dv[at(i - 1)];
            }
            l1v[at(i)] = l1 / d;
            l2v[at(i)] = b2 / d;
        }
    }
    failed
}

/// With `B` factorised: solve for γ and g and return `Σ w r²`.
fn solve(ws: &mut SplineWorkspace, y: &[f64], lx: f64) -> f64 {
    let m = ws.d.len();
    // Forward, diagonal and backward substitution.
    for i in 0..m {
        let mut u = ws.qty[i];
        if i >= 1 {
            u -= ws.l1[i - 1] * ws.u[i - 1];
        }
        if i >= 2 {
            u -= ws.l2[i - 2] * ws.u[i - 2];
        }
        ws.u[i] = u;
    }
    for i in (0..m).rev() {
        let mut gm = ws.u[i] / ws.d[i];
        if i + 1 < m {
            gm -= ws.l1[i] * ws.gamma[i + 1];
        }
        if i + 2 < m {
            gm -= ws.l2[i] * ws.gamma[i + 2];
        }
        ws.gamma[i] = gm;
    }
    // g = y − λ W⁻¹ Q γ.
    let mut rss = 0.0;
    for (i, &yi) in y.iter().enumerate() {
        let mut qg = 0.0;
        if i < m {
            qg += ws.qa[i] * ws.gamma[i];
        }
        if i >= 1 && i - 1 < m {
            qg += ws.qb[i - 1] * ws.gamma[i - 1];
        }
        if i >= 2 && i - 2 < m {
            qg += ws.qc[i - 2] * ws.gamma[i - 2];
        }
        let g = yi - lx * qg / ws.w[i];
        ws.g[i] = g;
        rss += ws.w[i] * (yi - g) * (yi - g);
    }
    rss
}

/// Forward, diagonal and backward substitution and `g = y − λ W⁻¹ Q γ` for `R` records
/// (interleaved as in [`factorise_lanes`]; `SHARED`: one set of factors for all), returning
/// each record's `Σ w r²`.
#[allow(clippy::too_many_arguments)]
fn solve_lanes<const R: usize, const SHARED: bool>(
    q: &QParts<'_>,
    fac: &Factors<'_>,
    qty: &[f64],
    ys: [&[f64]; R],
    lx: [f64; R],
    uv: &mut [f64],
    gv: &mut [f64],
) -> [f64; R] {
    let m = qty.len() / R;
    let n = m + 2;
    let f = |k: usize, r: usize| if SHARED { k } else { k * R + r };
    for i in 0..m {
        for r in 0..R {
            let at = |k: usize| k * R + r;
            let mut u = qty[at(i)];
            if i >= 1 {
                u -= fac.l1[f(i - 1, r)] * uv[at(i - 1)];
            }
            if i >= 2 {
                u -= fac.l2[f(i - 2, r)] * uv[at(i - 2)];
            }
            uv[at(i)] = u;
        }
    }
    for i in (0..m).rev() {
        for r in 0..R {
            let at = |k: usize| k * R + r;
            let mut gm = uv[at(i)] / fac.d[f(i, r)];
            if i + 1 < m {
                gm -= fac.l1[f(i, r)] * gv[at(i + 1)];
            }
            if i + 2 < m {
                gm -= fac.l2[f(i, r)] * gv[at(i + 2)];
            }
            gv[at(i)] = gm;
        }
    }
    let gv = &*gv;
    let fit = |i: usize, r: usize| -> f64 {
        let at = |k: usize| k * R + r;
        let mut qg = 0.0;
        if i < m {
            qg += q.qa[i] * gv[at(i)];
        }
        if i >= 1 && i - 1 < m {
            qg += q.qb[i - 1] * gv[at(i - 1)];
        }
        if i >= 2 && i - 2 < m {
            qg += q.qc[i - 2] * gv[at(i - 2)];
        }
        ys[r][i] - lx[r] * qg / q.w[i]
    };
    let mut rss = [0.0f64; R];
    for (i, &wi) in q.w.iter().enumerate().take(n) {
        for (r, (acc, y)) in rss.iter_mut().zip(ys.iter()).enumerate() {
            let (yi, g) = (y[i], fit(i, r));
            *acc += wi * (yi - g) * (yi - g);
        }
    }
    rss
}

/// With `B` factorised: `tr A = n − λ tr(B⁻¹ M)`.
fn trace(ws: &SplineWorkspace, n: usize, lx: f64) -> f64 {
    let m = ws.d.len();
    // Central band of B⁻¹ (Hutchinson & de Hoog 1985) and tr(B⁻¹ M).
    let (mut s0n, mut s0nn, mut s1n) = (0.0, 0.0, 0.0); // S[i+1][i+1], S[i+2][i+2], S[i+1][i+2]
    let mut tr = 0.0;
    for i in (0..m).rev() {
        let l1 = ws.l1[i];
        let l2 = ws.l2[i];
        let s2 = -l1 * s1n - l2 * s0nn;
        let s1 = -l1 * s0n - l2 * s1n;
        let s0 = 1.0 / ws.d[i] - l1 * s1 - l2 * s2;
        tr += s0 * ws.m0[i] + 2.0 * s1 * ws.m1[i] + 2.0 * s2 * ws.m2[i];
        s0nn = s0n;
        s0n = s0;
        s1n = s1;
    }
    n as f64 - lx * tr
}

/// `tr A` of `R` factorised records (interleaved): the central band of `B⁻¹` (Hutchinson &
/// de Hoog 1985) and `tr(B⁻¹ M)`.
fn trace_lanes<const R: usize>(
    bands: &Bands<'_>,
    fac: &Factors<'_>,
    n: usize,
    lx: [f64; R],
) -> [f64; R] {
    let m = n - 2;
    // S[i+1][i+1], S[i+2][i+2], S[i+1][i+2] per record.
    let (mut s0n, mut s0nn, mut s1n) = ([0.0f64; R], [0.0f64; R], [0.0f64; R]);
    let mut tr = [0.0f64; R];
    for i in (0..m).rev() {
        for r in 0..R {
            let l1 = fac.l1[i * R + r];
            let l2 = fac.l2[i * R + r];
            let s2 = -l1 * s1n[r] - l2 * s0nn[r];
            let s1 = -l1 * s0n[r] - l2 * s1n[r];
            let s0 = 1.0 / fac.d[i * R + r] - l1 * s1 - l2 * s2;
            tr[r] += s0 * bands.m0[i] + 2.0 * s1 * bands.m1[i] + 2.0 * s2 * bands.m2[i];
            s0nn[r] = s0n[r];
            s0n[r] = s0;
            s1n[r] = s1;
        }
    }
    std::array::from_fn(|r| n as f64 - lx[r] * tr[r])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// Dense Green–Silverman solve for comparison.
    fn dense(t: &[f64], y: &[f64], w: &[f64], lambda: f64) -> (Vec<f64>, f64) {
        let n = t.len();
        let m = n - 2;
        let h: Vec<f64> = (0..n - 1).map(|i| t[i + 1] - t[i]).collect();
        let mut q = DMatrix::zeros(n, m);
        let mut r = DMatrix::zeros(m, m);
        for j in 0..m {
            q[(j, j)] = 1.0 / h[j];
            q[(j + 1, j)] = -1.0 / h[j] - 1.0 / h[j + 1];
            q[(j + 2, j)] = 1.0 / h[j + 1];
            r[(j, j)] = (h[j] + h[j + 1]) / 3.0;
            if j + 1 < m {
                r[(j, j + 1)] = h[j + 1] / 6.0;
                r[(j + 1, j)] = h[j + 1] / 6.0;
            }
        }
        let wbar = w.iter().sum::<f64>() / n as f64;
        let winv = DMatrix::from_diagonal(&DVector::from_iterator(n, w.iter().map(|v| wbar / v)));
        // Hat matrix A = (I + λ W⁻¹ K)⁻¹ with K = Q R⁻¹ Qᵀ.
        let k = &q * r.clone().try_inverse().unwrap() * q.transpose();
        let a = (DMatrix::identity(n, n) + lambda * &winv * k)
            .try_inverse()
            .unwrap();
        let g = &a * DVector::from_column_slice(y);
        (g.iter().copied().collect(), a.trace())
    }

    #[test]
    fn banded_solution_and_trace_match_dense_solve() {
        let t: Vec<f64> = (0..12)
            .map(|i| (i as f64).powf(1.3) * 0.7 + 0.1 * (i as f64).sin())
            .collect();
        let y: Vec<f64> = t.iter().map(|x| (x * 0.9).sin() + 0.1 * x).collect();
        let w: Vec<f64> = (0..12).map(|i| 1.0 + 0.3 * (i % 3) as f64).collect();
        for &lambda in &[1e-3, 0.1, 3.0, 100.0] {
            let cfg = SplineConfig {
                smoothing: Smoothing::Fixed(lambda),
                ..Default::default()
            };
            let fit = smooth(&t, &y, Some(&w), &cfg).unwrap();
            let (g, tr) = dense(&t, &y, &w, lambda);
            for (a, b) in fit.value.iter().zip(&g) {
                assert!((a - b).abs() < 1e-9, "lambda {lambda}: {a} vs {b}");
            }
            // Trace from the band-inverse recursion, checked through a GCV-mode evaluation.
            let mut ws = SplineWorkspace::new();
            setup(&mut ws, &t, &y, Some(&w));
            let tscale = t[11] - t[0];
            let (_, edf) = evaluate(&mut ws, &y, lambda / tscale.powi(3), true).unwrap();
            assert!(
                (edf - tr).abs() < 1e-8,
                "lambda {lambda}: edf {edf} vs dense {tr}"
            );
        }
    }

    #[test]
    fn rate_matches_finite_difference_of_the_spline_pieces() {
        let t: Vec<f64> = (0..20).map(|i| i as f64 * 1e-7).collect();
        let y: Vec<f64> = t.iter().map(|x| (x * 2e6).sin() * 1e-6).collect();
        let cfg = SplineConfig {
            smoothing: Smoothing::Fixed(1e-30),
            ..Default::default()
        };
        let fit = smooth(&t, &y, None, &cfg).unwrap();
        // Central difference of the cubic piece through knot 10 using the spline formula.
        let i = 10;
        let h = t[i + 1] - t[i];
        let g = |s: f64| -> f64 {
            let (a, b) = (t[i], t[i + 1]);
            let (ga, gb) = (fit.second[i], fit.second[i + 1]);
            ((s - a) * fit.value[i + 1] + (b - s) * fit.value[i]) / h
                - (s - a) * (b - s) / 6.0 * ((1.0 + (s - a) / h) * gb + (1.0 + (b - s) / h) * ga)
        };
        let eps = h * 1e-4;
        let fd = (g(t[i] + eps) - g(t[i])) / eps;
        let mut ws = SplineWorkspace::new();
        let (mut v, mut r) = (vec![0.0; 20], vec![0.0; 20]);
        smooth_into(&t, &y, None, &cfg, &mut ws, &mut v, &mut r).unwrap();
        assert!(
            (fd - r[i]).abs() < 1e-4 * r[i].abs().max(1.0),
            "{fd} vs {}",
            r[i]
        );
    }

    /// The λ scan's shared factorisations give, bit for bit, what factorising afresh gives:
    /// per scan point against `evaluate`, and per record through one reused workspace (with
    /// the times, the weights and the grid changing in between) against a fresh workspace.
    #[test]
    fn shared_scan_factorisations_change_nothing() {
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut noise = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let even: Vec<f64> = (0..64).map(|i| i as f64 * 1e-7).collect();
        let uneven: Vec<f64> = (0..64)
            .map(|i| i as f64 * 1e-7 + (i % 3) as f64 * 2e-8)
            .collect();
        let weights: Vec<f64> = (0..64).map(|i| 1.0 + (i % 5) as f64 * 0.25).collect();
        let mut records = Vec::new();
        for r in 0..12 {
            let t = if r % 4 == 3 { &uneven } else { &even };
            let y: Vec<f64> = t
                .iter()
                .map(|x| 1e-6 * (x * 3e6 + r as f64).tanh() + 2e-8 * noise())
                .collect();
            let w = (r % 5 == 4).then_some(weights.as_slice());
            let grid = if r == 7 { 5 } else { 3 };
            records.push((t.clone(), y, w, grid));
        }
        let mut shared = SplineWorkspace::new();
        for (t, y, w, grid) in &records {
            let cfg = SplineConfig {
                grid_per_decade: *grid,
                ..SplineConfig::default()
            };
            let n = t.len();
            let (mut v1, mut r1) = (vec![0.0; n], vec![0.0; n]);
            let (mut v2, mut r2) = (vec![0.0; n], vec![0.0; n]);
            let a = smooth_into(t, y, *w, &cfg, &mut shared, &mut v1, &mut r1).unwrap();
            let mut fresh = SplineWorkspace::new();
            let b = smooth_into(t, y, *w, &cfg, &mut fresh, &mut v2, &mut r2).unwrap();
            assert_eq!(a, b);
            assert_eq!(v1, v2);
            assert_eq!(r1, r2);
            // Each scan point: the cached factors' solve and trace against `evaluate`.
            let m = n - 2;
            for (k, &edf) in shared.scan.edf.iter().enumerate() {
                let f = shared.scan.factors[3 * m * k..3 * m * (k + 1)].to_vec();
                let mut check = shared.clone();
                check.d.copy_from_slice(&f[..m]);
                check.l1.copy_from_slice(&f[m..2 * m]);
                check.l2.copy_from_slice(&f[2 * m..]);
                // The scan's λ, recovered from the grid as `smooth_into` builds it.
                let tr_r: f64 = check.r0[..m].iter().sum();
                let tr_m: f64 = check.m0[..m].iter().sum();
                let lo = (tr_r / tr_m * 1e-4).log10();
                let hi = (10.0 * n as f64).log10().max(lo + 2.0);
                let steps = ((hi - lo) * *grid as f64).ceil() as usize;
                let lx = 10f64.powf(lo + (hi - lo) * k as f64 / steps as f64);
                let mut again = shared.clone();
                let (rss, edf_again) = evaluate(&mut again, y, lx, true).unwrap();
                assert_eq!(again.d, check.d, "scan point {k}");
                assert_eq!(again.l1, check.l1);
                assert_eq!(again.l2, check.l2);
                assert_eq!(edf, edf_again, "scan point {k}");
                assert_eq!(solve(&mut check, y, lx), rss, "scan point {k}");
            }
            assert!(!shared.scan.edf.is_empty());
        }
    }

    /// Three records fitted side by side give, bit for bit, what three `smooth_into` calls
    /// give: GCV and known-σ records mixed, with and without weights, and the one-by-one
    /// fallbacks (a fixed λ, differing grids).
    #[test]
    fn records_fitted_side_by_side_match_one_by_one() {
        let t: Vec<f64> = (0..96)
            .map(|i| i as f64 * 1e-7 + (i % 2) as f64 * 1e-9)
            .collect();
        let weights: Vec<f64> = (0..96).map(|i| 1.0 + (i % 7) as f64 * 0.1).collect();
        let ys: Vec<Vec<f64>> = (0..3)
            .map(|c| {
                t.iter()
                    .enumerate()
                    .map(|(i, x)| {
                        let wave = 1e-6 * (x * 2e6 - 4.0 + c as f64).tanh();
                        wave + 3e-8 * (((i * 7919 + c * 104_729) % 1000) as f64 / 500.0 - 1.0)
                    })
                    .collect()
            })
            .collect();
        let gcv = SplineConfig::default();
        let sigma = SplineConfig {
            smoothing: Smoothing::NoiseSigma(1.7e-8),
            ..SplineConfig::default()
        };
        let fixed = SplineConfig {
            smoothing: Smoothing::Fixed(1e-21),
            ..SplineConfig::default()
        };
        let dense = SplineConfig {
            grid_per_decade: 4,
            ..SplineConfig::default()
        };
        let n = t.len();
        let cases: [([&SplineConfig; 3], bool, bool); 4] = [
            ([&gcv, &sigma, &gcv], false, true),
            ([&sigma, &gcv, &sigma], true, true),
            ([&gcv, &fixed, &gcv], false, false),
            ([&gcv, &dense, &gcv], false, false),
        ];
        let mut ws = SplineWorkspace::new();
        for (cfgs, weighted, interleaved) in cases {
            let w = weighted.then_some(weights.as_slice());
            let mut values = vec![vec![0.0; n]; 3];
            let mut rates = vec![vec![0.0; n]; 3];
            let (v, r) = (values.as_mut_slice(), rates.as_mut_slice());
            let ([v0, v1, v2], [r0, r1, r2]) = (v, r) else {
                unreachable!()
            };
            ws.grid_rss.clear();
            let infos = smooth_many_into(
                &t,
                [&ys[0], &ys[1], &ys[2]],
                w,
                cfgs,
                &mut ws,
                [v0, v1, v2],
                [r0, r1, r2],
            );
            assert_eq!(!ws.grid_rss.is_empty(), interleaved);
            for c in 0..3 {
                let (mut v, mut r) = (vec![0.0; n], vec![0.0; n]);
                let mut fresh = SplineWorkspace::new();
                let one = smooth_into(&t, &ys[c], w, cfgs[c], &mut fresh, &mut v, &mut r).unwrap();
                // Debug text: equal for equal bits, and for the NaN of a fixed λ's criterion.
                let many = format!("{:?}", infos[c].as_ref().unwrap());
                assert_eq!(many, format!("{one:?}"), "record {c}");
                assert_eq!(values[c], v, "record {c}");
                assert_eq!(rates[c], r, "record {c}");
            }
        }
    }
}
