//! Inverse-compositional Gauss–Newton (IC-GN) refinement of one subset.
//!
//! Minimises the ZNSSD between the reference subset and the deformed image warped by
//! `W(ξ; p)` (Baker & Matthews 2004, doi:10.1023/B:VISI.0000011205.11775.fd; for DIC with
//! ZNSSD: Pan, Li & Tong 2013, doi:10.1007/s11340-013-9717-6, eqs. 10–16):
//!
//! ```text
//! Δp = −H⁻¹ Σ J_iᵀ [ (f_i − f̄) − (Δf/Δg)(g(W(ξ_i; p)) − ḡ) ],    W(p) ← W(p) ∘ W(Δp)⁻¹
//! ```
//!
//! `H` and `J_i` belong to the reference subset and are precomputed
//! ([`super::subset::ReferenceSubset`]); `H` is the exact Gauss–Newton Hessian of ZNSSD,
//! built from `J_i` with the subset mean and the `f − f̄` direction projected out, and the
//! gradient is projected the same way (`Σ J̃ᵀ r = Σ Jᵀ r − (1 − C_ZNCC) Σ Jᵀ(f − f̄)`). Expanding the sum,
//! `Σ J(f − f̄) − k Σ J g + k ḡ Σ J` with `k = Δf/Δg`, lets one pass over the warped subset
//! collect everything an iteration needs (`Σg, Σg², Σ(f−f̄)g, Σ J g`), so nothing is stored per
//! pixel. Convergence: `‖Δp‖ = √(Δu² + Δv² + h²(Δu_x² + Δu_y² + Δv_x² + Δv_y²)) < ε` with `h`
//! the subset half-width — the largest motion of a subset pixel, px — or, in noisy images,
//! when the update is small against the solution's own uncertainty,
//! `√(Δpᵀ cov(p)⁻¹ Δp) < κ` (`convergence_sigma`, default 1). IC-GN's updates shrink
//! geometrically by a factor ρ ≈ 0.03–0.1 per iteration near the solution, so what further
//! iterations would still change is ≈ ρκ standard uncertainties: measured on a 2 %-noise pair
//! at subset 21, 0.033 σ RMS (0.05 % more random error) for 1.43 instead of 2.95 iterations.
//!
//! Uncertainty: the Gauss–Newton covariance `cov(p) = s² H⁻¹` with the residual variance
//! `s² = Σ r_i² / (n − 6) = Δf² C_ZNSSD / (n − 6)` (the same noise-over-gradient law as DICe's
//! σ estimate, σ_u ≈ √(2σ_n² / Σ f_x²) for equal noise in both images; Wang et al. 2009,
//! doi:10.1111/j.1475-1305.2008.00592.x).

use super::criterion::{zncc, znssd_from_zncc};
use super::interp::Interpolator;
use super::shape::Warp;
use super::status::PointStatus;
use super::subset::ReferenceSubset;

/// Stopping rules of one IC-GN solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcgnSettings {
    /// Converged when the largest pixel motion of an update is below this, px.
    pub convergence_px: f64,
    /// Also converged when the update is within this many standard uncertainties of the
    /// solution (`√(Δpᵀ cov(p)⁻¹ Δp)`, all six parameters); 0 disables the test.
    pub convergence_sigma: f64,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Diverged if the displacement moves farther than this from the initial guess, px.
    pub max_excursion_px: f64,
    /// The warped subset must keep this distance from the outer pixel centres, px (0 allows
    /// it to reach the pixel edges, half a pixel beyond).
    pub border_px: f64,
    /// Give up early (status `LowCorrelation`) on a subset whose ZNCC stays below this: from
    /// the [`GIVE_UP_AFTER`]-th iteration on, when it is below and rose by less than
    /// [`GIVE_UP_RISE`] in the last iteration, or from the [`GIVE_UP_ALWAYS`]-th on, when it
    /// is still below. `−∞` never gives up.
    pub give_up_cc: f64,
}

/// The iteration from which a subset whose ZNCC stalls below [`IcgnSettings::give_up_cc`] is
/// abandoned. A subset that will match rises fast: from a neighbour's warp (within 0.1 px)
/// or an FFT-CC guess (within ~0.5 px) its ZNCC is near its final value after two or three
/// updates; decorrelated subsets (a new pattern, a crack, smoke) had run to the iteration
/// cap, 41 % of all iterations on a frame with 12 % such points.
pub const GIVE_UP_AFTER: u32 = 4;
/// A rise of the ZNCC in one iteration below which a subset under the threshold has stalled.
pub const GIVE_UP_RISE: f64 = 0.01;
/// From this iteration on a subset still under the ZNCC threshold is abandoned, rising or not.
pub const GIVE_UP_ALWAYS: u32 = 10;

/// The result of one IC-GN solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcgnOutcome {
    /// Final warp.
    pub warp: Warp,
    /// ZNCC at the last evaluation.
    pub cc: f64,
    /// Iterations spent (deformed-subset evaluations).
    pub iterations: u32,
    /// `Converged`, `Diverged`, `OutOfBounds` or `LowCorrelation` (flat deformed subset); the
    /// ZNCC threshold is applied by the caller.
    pub status: PointStatus,
    /// Standard uncertainty of u, px.
    pub sigma_u_px: f64,
    /// Standard uncertainty of v, px.
    pub sigma_v_px: f64,
}

/// Refine `guess` for the reference subset `rs` against the deformed image model `def`.
/// `line` is scratch of at least `rs.size` values.
pub fn solve<I: Interpolator>(
    rs: &ReferenceSubset,
    def: &I,
    guess: Warp,
    settings: &IcgnSettings,
    line: &mut [f32],
) -> IcgnOutcome {
    let half = rs.half as f64;
    let (cx, cy) = (rs.cx as f64, rs.cy as f64);
    // The model is defined over the pixel areas, half a pixel beyond the outer centres.
    let lo = if settings.border_px > 0.0 {
        settings.border_px
    } else {
        -0.5
    };
    let xmax = def.width() as f64 - 1.0 - lo;
    let ymax = def.height() as f64 - 1.0 - lo;
    let pix = rs.pixels();
    let mut warp = guess;
    let mut out = IcgnOutcome {
        warp,
        cc: f64::NAN,
        iterations: 0,
        status: PointStatus::Diverged,
        sigma_u_px: f64::NAN,
        sigma_v_px: f64::NAN,
    };
    for it in 1..=settings.max_iterations {
        out.iterations = it as u32;
        let m = warp.matrix();
        // The warped square is convex: its corners bound it.
        for (sx, sy) in [(-half, -half), (half, -half), (-half, half), (half, half)] {
            let x = cx + m[0][0] * sx + m[0][1] * sy + m[0][2];
            let y = cy + m[1][0] * sx + m[1][1] * sy + m[1][2];
            if !(x >= lo && x < xmax && y >= lo && y < ymax) {
                out.status = PointStatus::OutOfBounds;
                out.warp = warp;
                return out;
            }
        }
        let sums = def.subset_sums(&pix, (cx, cy), &m, line);
        let (s1, s2, sfg) = (sums[0], sums[1], sums[2]);
        let b = [sums[3], sums[4], sums[5], sums[6], sums[7], sums[8]];
        let n = rs.n_eff;
        let gm = s1 / n;
        let dg2 = s2 - n * gm * gm;
        if dg2.is_nan() || dg2 <= 0.0 {
            out.status = PointStatus::LowCorrelation;
            out.warp = warp;
            return out;
        }
        let dg = dg2.sqrt();
        // Σ(f − f̄) = 0 exactly, so Σ(f − f̄)(g − ḡ) = Σ(f − f̄) g.
        let cc_prev = out.cc;
        out.cc = zncc(sfg, rs.delta_f, dg);
        let itn = it as u32;
        let rise = out.cc - cc_prev;
        if out.cc < settings.give_up_cc
            && ((itn >= GIVE_UP_AFTER && (rise.is_nan() || rise < GIVE_UP_RISE))
                || itn >= GIVE_UP_ALWAYS)
        {
            out.status = PointStatus::LowCorrelation;
            out.warp = warp;
            return out;
        }
        let k = rs.delta_f / dg;
        // Σ J̃ᵀ r with J̃ the projected steepest-descent images: Σ Jᵀ r − (1 − ZNCC) A.
        let mut grad = [0.0f64; 6];
        for (i, gi) in grad.iter_mut().enumerate() {
            *gi = rs.a[i] - k * b[i] + k * gm * rs.s[i] - (1.0 - out.cc) * rs.a[i];
        }
        let mut dp = [0.0f64; 6];
        for (i, d) in dp.iter_mut().enumerate() {
            *d = -(0..6).map(|j| rs.hinv[i][j] * grad[j]).sum::<f64>();
        }
        let delta = Warp { p: dp };
        warp = match warp.compose_inverse(&delta) {
            Some(w) => w,
            None => {
                out.status = PointStatus::Diverged;
                out.warp = warp;
                return out;
            }
        };
        let norm = (dp[0] * dp[0]
            + dp[3] * dp[3]
            + half * half * (dp[1] * dp[1] + dp[2] * dp[2] + dp[4] * dp[4] + dp[5] * dp[5]))
            .sqrt();
        let p = &warp.p;
        let excursion = (p[0] - guess.p[0]).hypot(p[3] - guess.p[3]);
        if !norm.is_finite()
            || excursion > settings.max_excursion_px
            || p[1].abs().max(p[2].abs()).max(p[4].abs()).max(p[5].abs()) > 1.0
        {
            out.status = PointStatus::Diverged;
            out.warp = warp;
            return out;
        }
        if norm < settings.convergence_px {
            out.status = PointStatus::Converged;
            break;
        }
        if settings.convergence_sigma > 0.0 {
            // The update in units of the solution's own uncertainty (module docs):
            // Δpᵀ cov⁻¹ Δp = Δpᵀ H Δp / s² = −Δp·∇ / s², since Δp = −H⁻¹∇.
            let dof = (rs.n_eff - 6.0).max(1.0);
            let s2 = rs.delta_f * rs.delta_f * znssd_from_zncc(out.cc).max(0.0) / dof;
            let chi2 = -(0..6).map(|i| dp[i] * grad[i]).sum::<f64>() / s2;
            // A noise-free exact match (s² = 0) never stops here: only ‖Δp‖ can end it.
            if s2 > 0.0 && chi2 < settings.convergence_sigma * settings.convergence_sigma {
                out.status = PointStatus::Converged;
                break;
            }
        }
    }
    out.warp = warp;
    if out.status == PointStatus::Converged {
        let dof = (rs.n_eff - 6.0).max(1.0);
        let s2 = rs.delta_f * rs.delta_f * znssd_from_zncc(out.cc).max(0.0) / dof;
        out.sigma_u_px = (s2 * rs.hinv[0][0]).sqrt();
        out.sigma_v_px = (s2 * rs.hinv[3][3]).sqrt();
    }
    out
}
