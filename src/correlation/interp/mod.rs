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
    /// `[−½, width − ½) × [−½, height − ½)` (the caller checks; this is the hot loop of the
    /// correlation and does not clamp; a point outside panics on an index).
    fn sample_line(&self, x0: f64, y0: f64, dx: f64, dy: f64, out: &mut [f32]) {
        for (k, o) in out.iter_mut().enumerate() {
            let t = k as f64;
            *o = self.value(x0 + t * dx, y0 + t * dy);
        }
    }
    /// Grey-level gradient `[∂I/∂x, ∂I/∂y]` of the model at the pixel centre `(i, j)`.
    fn gradient_at_node(&self, i: usize, j: usize) -> [f32; 2];
}
