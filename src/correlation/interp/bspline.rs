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

use super::Interpolator;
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
    /// Prefilter a frame into B-spline coefficients.
    pub fn new(frame: &Frame) -> Self {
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

    #[test]
    fn mirror_indexing() {
        assert_eq!(mirror(-1, 5), 1);
        assert_eq!(mirror(-2, 5), 2);
        assert_eq!(mirror(5, 5), 3);
        assert_eq!(mirror(6, 5), 2);
        assert_eq!(mirror(2, 5), 2);
    }
}
