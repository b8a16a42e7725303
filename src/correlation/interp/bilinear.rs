//! Bilinear interpolation, kept only as a comparison for the B-spline.

use super::Interpolator;
use crate::io::Frame;

/// Bilinear interpolation of a frame; gradients at pixel centres by central differences
/// (one-sided at the border).
#[derive(Debug, Clone)]
pub struct Bilinear {
    width: usize,
    height: usize,
    stride: usize,
    // One replicated column and row on every side, so that every tap of a point in
    // [−½, w − ½) × [−½, h − ½) exists.
    data: Vec<f32>,
}

impl Bilinear {
    /// Build from a frame.
    pub fn new(frame: &Frame) -> Self {
        let (w, h) = (frame.width, frame.height);
        let stride = w + 2;
        let mut data = vec![0.0; stride * (h + 2)];
        for j in 0..h + 2 {
            let src = j.saturating_sub(1).min(h.saturating_sub(1));
            for i in 0..w + 2 {
                let si = i.saturating_sub(1).min(w.saturating_sub(1));
                data[j * stride + i] = frame.data[src * w + si];
            }
        }
        Bilinear {
            width: w,
            height: h,
            stride,
            data,
        }
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> f32 {
        self.data[(j + 1) * self.stride + i + 1]
    }
}

impl Interpolator for Bilinear {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }
    #[inline]
    fn value(&self, x: f64, y: f64) -> f32 {
        let x = x.clamp(-0.5, self.width as f64 - 0.5 - 1e-9);
        let y = y.clamp(-0.5, self.height as f64 - 0.5 - 1e-9);
        let xf = x.floor();
        let yf = y.floor();
        let tx = (x - xf) as f32;
        let ty = (y - yf) as f32;
        let (i, j) = ((xf as isize + 1) as usize, (yf as isize + 1) as usize);
        let k = j * self.stride + i;
        let r0 = &self.data[k..k + 2];
        let r1 = &self.data[k + self.stride..k + self.stride + 2];
        let a = r0[0] + tx * (r0[1] - r0[0]);
        let b = r1[0] + tx * (r1[1] - r1[0]);
        a + ty * (b - a)
    }
    fn gradient_at_node(&self, i: usize, j: usize) -> [f32; 2] {
        let (w, h) = (self.width, self.height);
        let gx = if w < 2 {
            0.0
        } else if i == 0 {
            self.at(1, j) - self.at(0, j)
        } else if i + 1 >= w {
            self.at(i, j) - self.at(i - 1, j)
        } else {
            0.5 * (self.at(i + 1, j) - self.at(i - 1, j))
        };
        let gy = if h < 2 {
            0.0
        } else if j == 0 {
            self.at(i, 1) - self.at(i, 0)
        } else if j + 1 >= h {
            self.at(i, j) - self.at(i, j - 1)
        } else {
            0.5 * (self.at(i, j + 1) - self.at(i, j - 1))
        };
        [gx, gy]
    }
}
