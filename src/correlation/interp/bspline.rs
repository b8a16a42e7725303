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
//! Coefficients are computed once per frame (in `f64`, stored as `f32`) and padded by mirror
//! symmetry so that evaluation has no boundary branches.

use super::Interpolator;
use crate::io::Frame;

/// Pad on every side of the coefficient array (the kernel reaches one node left and two right).
const PAD: usize = 2;

/// Cubic B-spline model of a frame.
#[derive(Debug, Clone)]
pub struct BSpline3 {
    width: usize,
    height: usize,
    stride: usize,
    coef: Vec<f32>,
}

/// The four cubic B-spline weights of the nodes `⌊x⌋ − 1 … ⌊x⌋ + 2` for `t = x − ⌊x⌋`.
#[inline(always)]
pub(crate) fn weights(t: f32) -> [f32; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    let s = 1.0 - t;
    const SIXTH: f32 = 1.0 / 6.0;
    [
        s * s * s * SIXTH,
        (4.0 - 6.0 * t2 + 3.0 * t3) * SIXTH,
        (1.0 + 3.0 * (t + t2 - t3)) * SIXTH,
        t3 * SIXTH,
    ]
}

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
        let mut coef = vec![0.0f32; stride * rows];
        for pj in 0..rows {
            let j = mirror(pj as isize - PAD as isize, h);
            for pi in 0..stride {
                let i = mirror(pi as isize - PAD as isize, w);
                coef[pj * stride + pi] = c[j * w + i] as f32;
            }
        }
        BSpline3 {
            width: w,
            height: h,
            stride,
            coef,
        }
    }

    #[inline(always)]
    fn c(&self, pi: usize, pj: usize) -> f32 {
        self.coef[pj * self.stride + pi]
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
        let xf = x.floor();
        let yf = y.floor();
        let wx = weights((x - xf) as f32);
        let wy = weights((y - yf) as f32);
        // Padded index of node ⌊x⌋ − 1 is ⌊x⌋ − 1 + PAD.
        let base = (yf as isize + PAD as isize - 1) as usize * self.stride
            + (xf as isize + PAD as isize - 1) as usize;
        let mut acc = 0.0f32;
        for (r, wyr) in wy.iter().enumerate() {
            let k = base + r * self.stride;
            let row = &self.coef[k..k + 4];
            acc += wyr * (wx[0] * row[0] + wx[1] * row[1] + wx[2] * row[2] + wx[3] * row[3]);
        }
        acc
    }

    fn sample_line(&self, x0: f64, y0: f64, dx: f64, dy: f64, out: &mut [f32]) {
        let stride = self.stride;
        let coef = self.coef.as_slice();
        for (k, o) in out.iter_mut().enumerate() {
            let t = k as f64;
            let x = x0 + t * dx;
            let y = y0 + t * dy;
            let xf = x.floor();
            let yf = y.floor();
            let wx = weights((x - xf) as f32);
            let wy = weights((y - yf) as f32);
            let base = (yf as isize + PAD as isize - 1) as usize * stride
                + (xf as isize + PAD as isize - 1) as usize;
            let block = &coef[base..base + 3 * stride + 4];
            let mut acc = 0.0f32;
            for (r, wyr) in wy.iter().enumerate() {
                let row = &block[r * stride..r * stride + 4];
                acc += wyr * (wx[0] * row[0] + wx[1] * row[1] + wx[2] * row[2] + wx[3] * row[3]);
            }
            *o = acc;
        }
    }

    fn gradient_at_node(&self, i: usize, j: usize) -> [f32; 2] {
        // At a node the weights are (1, 4, 1)/6 and the derivative weights (−1, 0, 1)/2.
        let (pi, pj) = (i + PAD, j + PAD);
        let sx = |pj: usize| 0.5 * (self.c(pi + 1, pj) - self.c(pi - 1, pj));
        let sy = |pi: usize| 0.5 * (self.c(pi, pj + 1) - self.c(pi, pj - 1));
        let gx = (sx(pj - 1) + 4.0 * sx(pj) + sx(pj + 1)) / 6.0;
        let gy = (sy(pi - 1) + 4.0 * sy(pi) + sy(pi + 1)) / 6.0;
        [gx, gy]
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
    fn mirror_indexing() {
        assert_eq!(mirror(-1, 5), 1);
        assert_eq!(mirror(-2, 5), 2);
        assert_eq!(mirror(5, 5), 3);
        assert_eq!(mirror(6, 5), 2);
        assert_eq!(mirror(2, 5), 2);
    }
}
