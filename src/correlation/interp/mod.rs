//! Sub-pixel grey-level interpolation of a frame.
//!
//! The correlation kernels are generic over [`Interpolator`], so each implementation is
//! compiled into its own tight loop. [`BSpline3`] (cubic B-spline with an exact recursive
//! prefilter) is the one to measure with; [`Bilinear`] exists only as a documented comparison
//! (its systematic "S-curve" error is an order of magnitude larger; Schreier, Braasch & Sutton
//! 2000, doi:10.1117/1.1314593).
//!
//! Coordinates follow the crate convention: pixel centres at integer `(x, y)`, origin top-left.
//! Callers guarantee `−½ ≤ x < width − ½` and `−½ ≤ y < height − ½` (the pixel areas); the
//! implementations keep a padded, mirror-extended copy so that every tap of such a point is in
//! memory without a bounds branch.

mod bilinear;
mod bspline;

pub use bilinear::Bilinear;
pub use bspline::BSpline3;

/// A continuous model of a frame that can be sampled anywhere inside it.
pub trait Interpolator: Send + Sync {
    /// Width of the modelled frame, px.
    fn width(&self) -> usize;
    /// Height of the modelled frame, px.
    fn height(&self) -> usize;
    /// Interpolated grey level at `(x, y)`; points outside the modelled area are clamped onto
    /// its edge.
    fn value(&self, x: f64, y: f64) -> f32;
    /// Sample along a line: `out[k] = value(x0 + k·dx, y0 + k·dy)`. All points must lie inside
    /// `[−½, width − ½) × [−½, height − ½)` (the caller checks; it is on the correlation's hot
    /// path and does not clamp; a point outside panics on an index).
    fn sample_line(&self, x0: f64, y0: f64, dx: f64, dy: f64, out: &mut [f32]) {
        for (k, o) in out.iter_mut().enumerate() {
            let t = k as f64;
            *o = self.value(x0 + t * dx, y0 + t * dy);
        }
    }
    /// Grey-level gradient `[∂I/∂x, ∂I/∂y]` of the model at the pixel centre `(i, j)`.
    fn gradient_at_node(&self, i: usize, j: usize) -> [f32; 2];
    /// The sums of one IC-GN iteration over a whole subset ([`SubsetSums`]): the subset
    /// pixel `(ξ, η)` is sampled at `(c_x + m₀₀ξ + m₀₁η + m₀₂, c_y + m₁₀ξ + m₁₁η + m₁₂)`, which
    /// must lie inside the model (the caller checks the warped square's corners). `line` is
    /// scratch of at least `size` values.
    fn subset_sums(
        &self,
        pix: &SubsetPixels<'_>,
        centre: (f64, f64),
        m: &[[f64; 3]; 2],
        line: &mut [f32],
    ) -> SubsetSums {
        subset_sums_portable(self, pix, centre, m, line)
    }
}

/// A reference subset as IC-GN reads it: `size × size` pixels, row-major, all slices of
/// `size²` values except `xi_row`.
#[derive(Debug, Clone, Copy)]
pub struct SubsetPixels<'a> {
    /// Side, px.
    pub size: usize,
    /// Weights (1, or 0 where masked).
    pub w: &'a [f32],
    /// `w·(f − f̄)`.
    pub fcw: &'a [f32],
    /// `w·f_x`.
    pub gx: &'a [f32],
    /// `w·f_y`.
    pub gy: &'a [f32],
    /// `ξ = k − half` of one row (`size` values).
    pub xi_row: &'a [f32],
    /// `ξ` of every pixel.
    pub xi: &'a [f32],
    /// `η` of every pixel.
    pub eta: &'a [f32],
    /// `f̄`, subtracted from every sample: `g = sample − f̄`.
    pub f_mean: f32,
}

/// The nine sums of one IC-GN iteration, with `g = sample − f̄` and the weighted reference
/// values: `[Σ w g, Σ w g², Σ fcw·g, Σ g_x g, Σ g_x g ξ, Σ g_x g η, Σ g_y g, Σ g_y g ξ,
/// Σ g_y g η]` (the last six are `Σ Jᵀ g`).
pub type SubsetSums = [f64; 9];

/// [`Interpolator::subset_sums`] row by row: each row sampled with
/// [`Interpolator::sample_line`], summed in `f32` in order, the rows added in `f64` (the
/// reference the SIMD path is tested against).
pub fn subset_sums_portable<I: Interpolator + ?Sized>(
    model: &I,
    pix: &SubsetPixels<'_>,
    centre: (f64, f64),
    m: &[[f64; 3]; 2],
    line: &mut [f32],
) -> SubsetSums {
    let size = pix.size;
    let half = (size / 2) as f64;
    let line = &mut line[..size];
    let mut out = [0.0f64; 9];
    for r in 0..size {
        let eta = r as f64 - half;
        let x0 = centre.0 + m[0][2] - m[0][0] * half + m[0][1] * eta;
        let y0 = centre.1 + m[1][2] - m[1][0] * half + m[1][1] * eta;
        model.sample_line(x0, y0, m[0][0], m[1][0], line);
        let o = r * size;
        let (wr, fr, gxr, gyr, xi) = (
            &pix.w[o..o + size],
            &pix.fcw[o..o + size],
            &pix.gx[o..o + size],
            &pix.gy[o..o + size],
            &pix.xi_row[..size],
        );
        let mut acc = [0.0f32; 7];
        for k in 0..size {
            let g = line[k] - pix.f_mean;
            let wg = wr[k] * g;
            let tx = gxr[k] * g;
            let ty = gyr[k] * g;
            acc[0] += wg;
            acc[1] += wg * g;
            acc[2] += fr[k] * g;
            acc[3] += tx;
            acc[4] += tx * xi[k];
            acc[5] += ty;
            acc[6] += ty * xi[k];
        }
        out[0] += acc[0] as f64;
        out[1] += acc[1] as f64;
        out[2] += acc[2] as f64;
        out[3] += acc[3] as f64;
        out[4] += acc[4] as f64;
        out[5] += acc[3] as f64 * eta;
        out[6] += acc[5] as f64;
        out[7] += acc[6] as f64;
        out[8] += acc[5] as f64 * eta;
    }
    out
}
