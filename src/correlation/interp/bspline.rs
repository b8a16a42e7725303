//! Cubic B-spline interpolation with an exact prefilter.
//!
//! The image is modelled as `I(x, y) = Σ c[k, l] β³(x − k) β³(y − l)`. Interpolation (the model
//! passes through every pixel value) requires the coefficients `c` to be the image filtered by
//! the inverse of the sampled B-spline kernel `(1, 4, 1)/6`, done separably with one causal and
//! one anti-causal first-order recursion (pole `z = √3 − 2`) and mirror-symmetric boundaries:
//! Unser, Aldroubi & Eden 1993, "B-spline signal processing: Part II", IEEE TSP 41(2), 834–848,
//! doi:10.1109/78.193221, eqs. (2.5)–(2.8); initialisation as in Thévenaz, Blu & Unser 2000,
//! "Interpolation revisited", IEEE TMI 19(7), 739–758, doi:10.1109/42.875199, Appendix.
//!
//! Coefficients are computed once per frame (in `f64`) with mirror-symmetric extension, then
//! turned into a look-up table of the bicubic polynomial of every pixel cell,
//! `I(x₀ + t_x, y₀ + t_y) = Σ a_qp t_y^q t_x^p` with `a = Mᵀ C M` (`C` the 4×4 coefficient block,
//! `M` the B-spline basis matrix) — the "interpolation coefficient look-up table" of Pan, Li &
//! Tong 2013 (doi:10.1007/s11340-013-9717-6, §2.3). A sample then reads 16 contiguous `f32` and
//! costs two Horner schemes; the table (64 bytes per pixel) is built once per deformed frame.

use super::{subset_sums_portable, Interpolator, SubsetPixels, SubsetSums};
use crate::io::Frame;

/// Pad on every side of the coefficient array (the kernel reaches one node left and two right).
const PAD: usize = 2;

/// Cubic B-spline model of a frame.
#[derive(Debug, Clone)]
pub struct BSpline3 {
    width: usize,
    height: usize,
    /// Cells per row: `width + 1` (cell `ci` spans `x ∈ [ci − 1, ci)`).
    cells_x: usize,
    /// Run IC-GN passes with AVX2/FMA (`subset_sums_avx2`); set when the processor has them.
    simd: bool,
    /// 16 polynomial coefficients per cell, `a[q·4 + p]` of `t_y^q t_x^p`.
    lut: Vec<f32>,
}

/// B-spline basis as polynomials: weight of node `c` is `Σ_p BASIS[c][p] t^p`.
const BASIS: [[f64; 4]; 4] = [
    [1.0 / 6.0, -3.0 / 6.0, 3.0 / 6.0, -1.0 / 6.0],
    [4.0 / 6.0, 0.0, -6.0 / 6.0, 3.0 / 6.0],
    [1.0 / 6.0, 3.0 / 6.0, 3.0 / 6.0, -3.0 / 6.0],
    [0.0, 0.0, 0.0, 1.0 / 6.0],
];

impl BSpline3 {
    /// Prefilter a frame into B-spline coefficients. IC-GN rows run on AVX2/FMA when the
    /// processor has them.
    pub fn new(frame: &Frame) -> Self {
        Self::with_simd(frame, simd_available())
    }

    /// As [`BSpline3::new`], choosing the IC-GN row kernel: `simd = false` forces the portable
    /// one (`true` falls back to it on processors without AVX2/FMA).
    pub fn with_simd(frame: &Frame, simd: bool) -> Self {
        let (w, h) = (frame.width, frame.height);
        let mut c: Vec<f64> = frame.data.iter().map(|&v| v as f64).collect();
        let mut line = vec![0.0; w.max(h)];
        if w > 1 {
            for j in 0..h {
                prefilter_line(&mut c[j * w..(j + 1) * w]);
            }
        }
        if h > 1 {
            for i in 0..w {
                for j in 0..h {
                    line[j] = c[j * w + i];
                }
                prefilter_line(&mut line[..h]);
                for j in 0..h {
                    c[j * w + i] = line[j];
                }
            }
        }
        let stride = w + 2 * PAD;
        let rows = h + 2 * PAD;
        let mut coef = vec![0.0f64; stride * rows];
        for pj in 0..rows {
            let j = mirror(pj as isize - PAD as isize, h);
            for pi in 0..stride {
                let i = mirror(pi as isize - PAD as isize, w);
                coef[pj * stride + pi] = c[j * w + i];
            }
        }
        // Cell (ci, cj) covers nodes ci − 2 … ci + 1 (image columns), i.e. padded ci … ci + 3.
        let cells_x = w + 1;
        let cells_y = h + 1;
        let mut lut = vec![0.0f32; cells_x * cells_y * 16];
        for cj in 0..cells_y {
            for ci in 0..cells_x {
                let mut blk = [[0.0f64; 4]; 4];
                for (r, row) in blk.iter_mut().enumerate() {
                    let k = (cj + r) * stride + ci;
                    row.copy_from_slice(&coef[k..k + 4]);
                }
                // t = Cᵀ-side: u[r][p] = Σ_c C[r][c] M[c][p]; a[q][p] = Σ_r M[r][q] u[r][p].
                let mut u = [[0.0f64; 4]; 4];
                for r in 0..4 {
                    for p in 0..4 {
                        u[r][p] = (0..4).map(|c| blk[r][c] * BASIS[c][p]).sum();
                    }
                }
                let o = (cj * cells_x + ci) * 16;
                for q in 0..4 {
                    for p in 0..4 {
                        let a: f64 = (0..4).map(|r| BASIS[r][q] * u[r][p]).sum();
                        lut[o + q * 4 + p] = a as f32;
                    }
                }
            }
        }
        BSpline3 {
            width: w,
            height: h,
            cells_x,
            simd: simd && simd_available(),
            lut,
        }
    }

    /// The 16 coefficients of the cell holding `(x, y)` and the offsets `(t_x, t_y)` in it.
    /// Requires `x, y ≥ −½`.
    #[inline(always)]
    fn cell(&self, x: f64, y: f64) -> ([f32; 16], f32, f32) {
        let (ci, tx) = split(x + 1.0);
        let (cj, ty) = split(y + 1.0);
        let o = (cj * self.cells_x + ci) * 16;
        let s = &self.lut[o..o + 16];
        let mut a = [0.0f32; 16];
        a.copy_from_slice(s);
        (a, tx as f32, ty as f32)
    }
}

/// Integer and fractional part of `v ≥ ½` without a libm `floor` or a saturating cast:
/// adding 1.5·2⁵² rounds `v − ½` to an integer in the low mantissa bits. At an exact integer
/// this may return `(⌊v⌋ − 1, 1)`, which evaluates identically (the spline is C² across cells).
#[inline(always)]
fn split(v: f64) -> (usize, f64) {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let r = (v - 0.5) + MAGIC;
    let i = r.to_bits().wrapping_sub(MAGIC.to_bits()) as usize;
    (i, v - (r - MAGIC))
}

/// `Σ a_qp t_y^q t_x^p` by Horner in t_y (four lanes at once) then in t_x.
#[inline(always)]
fn eval(a: &[f32; 16], tx: f32, ty: f32) -> f32 {
    let mut v = [0.0f32; 4];
    for p in 0..4 {
        v[p] = a[p] + ty * (a[4 + p] + ty * (a[8 + p] + ty * a[12 + p]));
    }
    v[0] + tx * (v[1] + tx * (v[2] + tx * v[3]))
}

/// Whether this processor runs `BSpline3::subset_sums_avx2`.
fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        crate::solver::lanes::avx2_fma()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
impl BSpline3 {
    /// [`Interpolator::subset_sums`] four pixels at a time in 128-bit lanes with FMA (the
    /// 128-bit form runs at full rate on every AVX2 processor, also where 256-bit operations
    /// are split in two), over the subset as one flat sequence (no per-row set-up or tail).
    ///
    /// The warped centre is split into cell and offset in `f64`; the offsets of the pixels
    /// from it, `m₀₀ξ + m₀₁η`, `m₁₀ξ + m₁₁η` (≤ 25 px), in `f32` (error < 4e-6 px). Each
    /// sample is the portable path's Horner scheme — in `t_y` on its cell's four rows of
    /// coefficients (four loads), then, after a 4 × 4 transpose, in `t_x` across the four
    /// samples — with fused multiply–adds, so the value agrees to `f32` rounding. The nine
    /// sums run in four `f32` lanes, flushed to `f64` every 64 pixels (as the portable path
    /// flushes every row). The last `n mod 4` pixels are a final block overlapping the
    /// previous one, its repeated lanes masked. Table offsets are clamped into the table, so
    /// no position can read outside it.
    ///
    /// # Safety
    /// The processor must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn subset_sums_avx2(
        &self,
        pix: &SubsetPixels<'_>,
        centre: (f64, f64),
        m: &[[f64; 3]; 2],
    ) -> SubsetSums {
        use std::arch::x86_64::*;
        let n = pix.size * pix.size;
        assert!(
            n >= 4
                && pix.w.len() >= n
                && pix.fcw.len() >= n
                && pix.gx.len() >= n
                && pix.gy.len() >= n
                && pix.xi.len() >= n
                && pix.eta.len() >= n
        );
        let lut = self.lut.as_ptr();
        // Cell (ci, cj) holds x + 1 ∈ [ci, ci + 1).
        let (xs, ys) = (centre.0 + m[0][2] + 1.0, centre.1 + m[1][2] + 1.0);
        let (cx0, cy0) = (xs.floor(), ys.floor());
        let base = (cy0 * self.cells_x as f64 + cx0) * 16.0;
        let vbase = _mm_set1_epi32(base.clamp(0.0, i32::MAX as f64) as i32);
        let fx0 = _mm_set1_ps((xs - cx0) as f32);
        let fy0 = _mm_set1_ps((ys - cy0) as f32);
        let (m00, m01) = (_mm_set1_ps(m[0][0] as f32), _mm_set1_ps(m[0][1] as f32));
        let (m10, m11) = (_mm_set1_ps(m[1][0] as f32), _mm_set1_ps(m[1][1] as f32));
        let stride = _mm_set1_epi32(self.cells_x as i32);
        let max_off = _mm_set1_epi32((self.lut.len() - 16) as i32);
        let zero_i = _mm_setzero_si128();
        let fm = _mm_set1_ps(pix.f_mean);
        let mut acc = [_mm_setzero_ps(); 9];
        let mut total = [0.0f64; 9];
        let flush = |acc: &mut [__m128; 9], total: &mut [f64; 9]| {
            for (t, a) in total.iter_mut().zip(acc.iter_mut()) {
                let mut l = [0.0f32; 4];
                _mm_storeu_ps(l.as_mut_ptr(), *a);
                *t += ((l[0] + l[1]) + (l[2] + l[3])) as f64;
                *a = _mm_setzero_ps();
            }
        };
        let (w, fcw, gx, gy) = (
            pix.w.as_ptr(),
            pix.fcw.as_ptr(),
            pix.gx.as_ptr(),
            pix.gy.as_ptr(),
        );
        let (xi, eta) = (pix.xi.as_ptr(), pix.eta.as_ptr());
        let mut k = 0usize;
        let mut blocks = 0u32;
        loop {
            // The last block overlaps the previous one; its first lanes are masked.
            let (at, mask) = if k + 4 <= n {
                (k, _mm_castsi128_ps(_mm_set1_epi32(-1)))
            } else if k < n {
                let skip = (k + 4 - n) as i32;
                let lane = _mm_set_epi32(3, 2, 1, 0);
                (
                    n - 4,
                    _mm_castsi128_ps(_mm_cmpgt_epi32(lane, _mm_set1_epi32(skip - 1))),
                )
            } else {
                break;
            };
            let vxi = _mm_loadu_ps(xi.add(at));
            let veta = _mm_loadu_ps(eta.add(at));
            let px = _mm_fmadd_ps(vxi, m00, _mm_fmadd_ps(veta, m01, fx0));
            let py = _mm_fmadd_ps(vxi, m10, _mm_fmadd_ps(veta, m11, fy0));
            let flx = _mm_floor_ps(px);
            let fly = _mm_floor_ps(py);
            let tx = _mm_sub_ps(px, flx);
            let ty = _mm_sub_ps(py, fly);
            let di = _mm_cvtps_epi32(flx);
            let dj = _mm_cvtps_epi32(fly);
            let rel = _mm_slli_epi32(_mm_add_epi32(_mm_mullo_epi32(dj, stride), di), 4);
            let cell = _mm_min_epi32(_mm_max_epi32(_mm_add_epi32(vbase, rel), zero_i), max_off);
            let mut off = [0i32; 4];
            _mm_storeu_si128(off.as_mut_ptr().cast(), cell);
            // Horner in t_y over the cell's rows: v_s[p] = Σ_q a_qp t_y^q.
            let horner_y = |o: i32, t: __m128| -> __m128 {
                let p = lut.add(o as usize);
                let v = _mm_loadu_ps(p.add(12));
                let v = _mm_fmadd_ps(v, t, _mm_loadu_ps(p.add(8)));
                let v = _mm_fmadd_ps(v, t, _mm_loadu_ps(p.add(4)));
                _mm_fmadd_ps(v, t, _mm_loadu_ps(p))
            };
            let v0 = horner_y(off[0], _mm_shuffle_ps::<0x00>(ty, ty));
            let v1 = horner_y(off[1], _mm_shuffle_ps::<0x55>(ty, ty));
            let v2 = horner_y(off[2], _mm_shuffle_ps::<0xAA>(ty, ty));
            let v3 = horner_y(off[3], _mm_shuffle_ps::<0xFF>(ty, ty));
            // Transpose: c_p = [v_0p, v_1p, v_2p, v_3p], then Horner in t_x.
            let t0 = _mm_unpacklo_ps(v0, v1);
            let t1 = _mm_unpacklo_ps(v2, v3);
            let t2 = _mm_unpackhi_ps(v0, v1);
            let t3 = _mm_unpackhi_ps(v2, v3);
            let c0 = _mm_movelh_ps(t0, t1);
            let c1 = _mm_movehl_ps(t1, t0);
            let c2 = _mm_movelh_ps(t2, t3);
            let c3 = _mm_movehl_ps(t3, t2);
            let v = _mm_fmadd_ps(_mm_fmadd_ps(_mm_fmadd_ps(c3, tx, c2), tx, c1), tx, c0);
            let g = _mm_and_ps(_mm_sub_ps(v, fm), mask);
            let wg = _mm_mul_ps(_mm_loadu_ps(w.add(at)), g);
            let tgx = _mm_mul_ps(_mm_loadu_ps(gx.add(at)), g);
            let tgy = _mm_mul_ps(_mm_loadu_ps(gy.add(at)), g);
            acc[0] = _mm_add_ps(acc[0], wg);
            acc[1] = _mm_fmadd_ps(wg, g, acc[1]);
            acc[2] = _mm_fmadd_ps(_mm_loadu_ps(fcw.add(at)), g, acc[2]);
            acc[3] = _mm_add_ps(acc[3], tgx);
            acc[4] = _mm_fmadd_ps(tgx, vxi, acc[4]);
            acc[5] = _mm_fmadd_ps(tgx, veta, acc[5]);
            acc[6] = _mm_add_ps(acc[6], tgy);
            acc[7] = _mm_fmadd_ps(tgy, vxi, acc[7]);
            acc[8] = _mm_fmadd_ps(tgy, veta, acc[8]);
            k += 4;
            blocks += 1;
            if blocks % 16 == 0 {
                flush(&mut acc, &mut total);
            }
        }
        flush(&mut acc, &mut total);
        total
    }
}

/// Whole-sample mirror index into `0..n`.
fn mirror(k: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let period = 2 * (n as isize - 1);
    let mut m = k.rem_euclid(period);
    if m >= n as isize {
        m = period - m;
    }
    m as usize
}

/// In-place cubic B-spline prefilter of one line with mirror boundaries.
fn prefilter_line(c: &mut [f64]) {
    let n = c.len();
    if n < 2 {
        return;
    }
    let z = 3f64.sqrt() - 2.0;
    let lambda = (1.0 - z) * (1.0 - 1.0 / z);
    for v in c.iter_mut() {
        *v *= lambda;
    }
    // Causal initialisation: Σ z^k c[k] over the mirrored signal.
    let horizon = ((1e-12f64).ln() / z.abs().ln()).ceil() as usize;
    c[0] = if horizon < n {
        let mut zn = z;
        let mut sum = c[0];
        for &ck in c.iter().take(horizon).skip(1) {
            sum += zn * ck;
            zn *= z;
        }
        sum
    } else {
        let iz = 1.0 / z;
        let mut zn = z;
        let mut z2n = z.powi(n as i32 - 1);
        let mut sum = c[0] + z2n * c[n - 1];
        z2n = z2n * z2n * iz;
        for &ck in c.iter().take(n - 1).skip(1) {
            sum += (zn + z2n) * ck;
            zn *= z;
            z2n *= iz;
        }
        sum / (1.0 - zn * zn)
    };
    for k in 1..n {
        c[k] += z * c[k - 1];
    }
    c[n - 1] = (z / (z * z - 1.0)) * (z * c[n - 2] + c[n - 1]);
    for k in (0..n - 1).rev() {
        c[k] = z * (c[k + 1] - c[k]);
    }
}

impl Interpolator for BSpline3 {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }

    #[inline]
    fn value(&self, x: f64, y: f64) -> f32 {
        // Clamped to the modelled area, so a stray point cannot index outside the table.
        let x = x.clamp(-0.5, self.width as f64 - 0.5 - 1e-9);
        let y = y.clamp(-0.5, self.height as f64 - 0.5 - 1e-9);
        let (a, tx, ty) = self.cell(x, y);
        eval(&a, tx, ty)
    }

    fn sample_line(&self, x0: f64, y0: f64, dx: f64, dy: f64, out: &mut [f32]) {
        for (k, o) in out.iter_mut().enumerate() {
            let t = k as f64;
            let (a, tx, ty) = self.cell(x0 + t * dx, y0 + t * dy);
            *o = eval(&a, tx, ty);
        }
    }

    fn subset_sums(
        &self,
        pix: &SubsetPixels<'_>,
        centre: (f64, f64),
        m: &[[f64; 3]; 2],
        line: &mut [f32],
    ) -> SubsetSums {
        #[cfg(target_arch = "x86_64")]
        if self.simd {
            // SAFETY: `simd` is only set when the processor has AVX2 and FMA.
            return unsafe { self.subset_sums_avx2(pix, centre, m) };
        }
        subset_sums_portable(self, pix, centre, m, line)
    }

    fn gradient_at_node(&self, i: usize, j: usize) -> [f32; 2] {
        // At a node t = 0: the value is a₀₀, ∂/∂x = a₀₁, ∂/∂y = a₁₀ of cell (i + 1, j + 1).
        let o = ((j + 1) * self.cells_x + i + 1) * 16;
        [self.lut[o + 1], self.lut[o + 4]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: usize, h: usize, f: impl Fn(f64, f64) -> f64) -> Frame {
        let mut fr = Frame::zeros(w, h, 16);
        for j in 0..h {
            for i in 0..w {
                fr.data[j * w + i] = f(i as f64, j as f64) as f32;
            }
        }
        fr
    }

    #[test]
    fn interpolates_the_pixels() {
        let fr = frame(13, 9, |x, y| {
            (0.7 * x).sin() * 50.0 + (0.3 * y).cos() * 20.0 + x * y
        });
        let b = BSpline3::new(&fr);
        for j in 0..9 {
            for i in 0..13 {
                let v = b.value(i as f64, j as f64);
                assert!(
                    (v - fr.get(i, j)).abs() < 1e-3,
                    "({i},{j}): {v} vs {}",
                    fr.get(i, j)
                );
            }
        }
    }

    #[test]
    fn reproduces_a_smooth_function_between_nodes() {
        let f = |x: f64, y: f64| 100.0 + 40.0 * (0.4 * x).sin() * (0.3 * y).cos();
        let fr = frame(40, 40, f);
        let b = BSpline3::new(&fr);
        let mut out = [0.0f32; 7];
        b.sample_line(10.3, 12.6, 0.91, 0.17, &mut out);
        for (k, o) in out.iter().enumerate() {
            let (x, y) = (10.3 + 0.91 * k as f64, 12.6 + 0.17 * k as f64);
            // Cubic B-spline error for a band-limited signal at ω = 0.4: ~ (ω^4/720)·amplitude·…
            assert!(
                (*o as f64 - f(x, y)).abs() < 0.02,
                "at ({x},{y}): {o} vs {}",
                f(x, y)
            );
            assert!((b.value(x, y) - o).abs() < 1e-4);
        }
        let [gx, gy] = b.gradient_at_node(20, 20);
        let (ex, ey) = (
            40.0 * 0.4 * (8.0f64).cos() * (6.0f64).cos(),
            -40.0 * 0.3 * (8.0f64).sin() * (6.0f64).sin(),
        );
        assert!((gx as f64 - ex).abs() < 0.02 && (gy as f64 - ey).abs() < 0.02);
    }

    #[test]
    fn node_gradient_is_the_model_derivative() {
        let fr = frame(20, 16, |x, y| {
            80.0 + 30.0 * (0.9 * x + 0.2 * y).sin() + 3.0 * x * y
        });
        let b = BSpline3::new(&fr);
        let e = 1e-2;
        for (i, j) in [(3, 4), (10, 8), (17, 12)] {
            let (x, y) = (i as f64, j as f64);
            let fx = (b.value(x + e, y) - b.value(x - e, y)) as f64 / (2.0 * e);
            let fy = (b.value(x, y + e) - b.value(x, y - e)) as f64 / (2.0 * e);
            let [gx, gy] = b.gradient_at_node(i, j);
            // O(e²) truncation plus f32 rounding of values ~100 over 2e.
            assert!((gx as f64 - fx).abs() < 2e-2 && (gy as f64 - fy).abs() < 2e-2);
        }
    }

    proptest::proptest! {
        /// The model is continuous across cell borders and agrees with `sample_line`.
        #[test]
        fn continuous_across_cells(x in 0.5f64..30.0, y in 0.5f64..20.0, e in 1e-7f64..1e-5) {
            let fr = frame(33, 23, |x, y| 90.0 + 40.0 * (0.7 * x).sin() * (0.5 * y + 0.3).cos());
            let b = BSpline3::new(&fr);
            let xi = x.floor();
            let (l, r) = (b.value(xi - e, y), b.value(xi + e, y));
            proptest::prop_assert!((l - r).abs() < 1e-3, "{l} vs {r} at x = {xi}");
            let mut out = [0.0f32; 2];
            b.sample_line(x, y, 0.37, -0.11, &mut out);
            proptest::prop_assert!((out[1] - b.value(x + 0.37, y - 0.11)).abs() < 1e-4);
        }
    }

    /// A textured frame for the SIMD tests: a sum of oblique waves, grey levels 100–900.
    fn texture(w: usize, h: usize, shift: (f64, f64)) -> Frame {
        frame(w, h, |x, y| {
            let (x, y) = (x - shift.0, y - shift.1);
            500.0
                + 150.0 * (0.83 * x + 0.31 * y).sin()
                + 120.0 * (0.47 * x - 0.91 * y + 1.0).cos()
                + 90.0 * (1.37 * x + 1.11 * y).sin() * (0.29 * y).cos()
        })
    }

    /// The AVX2/FMA kernel gives the portable sums within their `f32` rounding: sample and
    /// accumulation order differ, so each sum may differ by a few ulps of its terms'
    /// magnitude (≤ 64 terms per `f32` partial sum, ε = 6e-8: bound 1e-5 of Σ|term|). Subsets
    /// of 7 … 33 px (every remainder of size² mod 4), any affine warp within the IC-GN limits,
    /// reaching the frame's edges, with masked pixels.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn simd_sums_match_the_portable_sums() {
        use crate::correlation::interp::subset_sums_portable;
        if !simd_available() {
            eprintln!("no AVX2/FMA on this processor: the SIMD path is not exercised");
            return;
        }
        let (fw, fh) = (72usize, 60usize);
        let fr = texture(fw, fh, (0.0, 0.0));
        let simd = BSpline3::with_simd(&fr, true);
        let port = BSpline3::with_simd(&fr, false);
        assert!(simd.simd && !port.simd);
        let mut rng = 12345u64;
        let mut uni = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut line = vec![0.0f32; 40];
        let mut checked = 0;
        for size in (7..=33usize).step_by(2) {
            let n = size * size;
            let half = (size / 2) as f64;
            for _ in 0..30 {
                let m = [
                    [1.0 + 0.1 * (uni() - 0.5), 0.1 * (uni() - 0.5), 0.0],
                    [0.1 * (uni() - 0.5), 1.0 + 0.1 * (uni() - 0.5), 0.0],
                ];
                let reach = 1.2 * half + 0.5;
                let cx = -0.5 + reach + uni() * (fw as f64 - 2.0 * reach);
                let cy = -0.5 + reach + uni() * (fh as f64 - 2.0 * reach);
                let w: Vec<f32> = (0..n).map(|k| if k % 9 == 4 { 0.0 } else { 1.0 }).collect();
                let mut rnd = |s: f64| -> Vec<f32> {
                    (0..n).map(|k| w[k] * (s * (uni() - 0.5)) as f32).collect()
                };
                let (fcw, gx, gy) = (rnd(200.0), rnd(150.0), rnd(150.0));
                let xi_row: Vec<f32> = (0..size).map(|k| k as f32 - half as f32).collect();
                let xi: Vec<f32> = (0..n).map(|k| xi_row[k % size]).collect();
                let eta: Vec<f32> = (0..n).map(|k| xi_row[k / size]).collect();
                let pix = SubsetPixels {
                    size,
                    w: &w,
                    fcw: &fcw,
                    gx: &gx,
                    gy: &gy,
                    xi_row: &xi_row,
                    xi: &xi,
                    eta: &eta,
                    f_mean: 480.0,
                };
                let a = simd.subset_sums(&pix, (cx, cy), &m, &mut line);
                let b = subset_sums_portable(&port, &pix, (cx, cy), &m, &mut line);
                // Σ|term| of each sum, from samples of the model.
                let mut mag = [0.0f64; 9];
                for k in 0..n {
                    let (x, e) = (xi[k] as f64, eta[k] as f64);
                    let sx = cx + m[0][0] * x + m[0][1] * e;
                    let sy = cy + m[1][0] * x + m[1][1] * e;
                    let g = (port.value(sx, sy) as f64 - 480.0).abs();
                    let (wk, f, tx, ty) = (
                        w[k] as f64,
                        fcw[k].abs() as f64,
                        (gx[k] as f64).abs() * g,
                        (gy[k] as f64).abs() * g,
                    );
                    let t = [
                        wk * g,
                        wk * g * g,
                        f * g,
                        tx,
                        tx * x.abs(),
                        tx * e.abs(),
                        ty,
                        ty * x.abs(),
                        ty * e.abs(),
                    ];
                    for (mm, v) in mag.iter_mut().zip(t) {
                        *mm += v;
                    }
                }
                for i in 0..9 {
                    assert!(
                        (a[i] - b[i]).abs() <= 1e-5 * mag[i] + 1e-6,
                        "size {size}, sum {i}: simd {} portable {} (Σ|term| {})",
                        a[i],
                        b[i],
                        mag[i]
                    );
                }
                checked += 1;
            }
        }
        assert_eq!(checked, 14 * 30);
    }

    /// Whole IC-GN solves on the SIMD and the portable model converge to the same warp: within
    /// 2e-5 px (the solves stop at updates below 1e-4 px here, so the two paths' rounding
    /// differences only move the stopping point along a converging sequence).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn simd_and_portable_solves_agree() {
        use crate::correlation::icgn::{solve, IcgnSettings};
        use crate::correlation::shape::Warp;
        use crate::correlation::subset::{ReferenceImage, ReferenceSubset};
        if !simd_available() {
            eprintln!("no AVX2/FMA on this processor: the SIMD path is not exercised");
            return;
        }
        let (u, v) = (0.37, -0.61);
        let reference = texture(80, 64, (0.0, 0.0));
        let deformed = texture(80, 64, (u, v));
        let img = ReferenceImage::new(&reference, &BSpline3::new(&reference), None);
        let simd = BSpline3::with_simd(&deformed, true);
        let port = BSpline3::with_simd(&deformed, false);
        let settings = IcgnSettings {
            convergence_px: 1e-4,
            convergence_sigma: 0.0,
            max_iterations: 30,
            max_excursion_px: 8.0,
            border_px: 2.0,
            give_up_cc: f64::NEG_INFINITY,
        };
        let mut rs = ReferenceSubset::new(21);
        let mut line = vec![0.0f32; 21];
        let mut n = 0;
        for cy in (14..50).step_by(5) {
            for cx in (14..66).step_by(5) {
                rs.load(&img, cx, cy).expect("textured subset");
                let g = Warp::translation(0.0, 0.0);
                let a = solve(&rs, &simd, g, &settings, &mut line);
                let b = solve(&rs, &port, g, &settings, &mut line);
                assert_eq!(a.status, b.status);
                for k in 0..6 {
                    assert!(
                        (a.warp.p[k] - b.warp.p[k]).abs() < 2e-5,
                        "({cx},{cy}) p[{k}]: {} vs {}",
                        a.warp.p[k],
                        b.warp.p[k]
                    );
                }
                assert!((a.warp.p[0] - u).abs() < 2e-3 && (a.warp.p[3] - v).abs() < 2e-3);
                assert!((a.cc - b.cc).abs() < 1e-6);
                n += 1;
            }
        }
        assert!(n > 80);
    }

    #[test]
    fn mirror_indexing() {
        assert_eq!(mirror(-1, 5), 1);
        assert_eq!(mirror(-2, 5), 2);
        assert_eq!(mirror(5, 5), 3);
        assert_eq!(mirror(6, 5), 2);
        assert_eq!(mirror(2, 5), 2);
    }
}
