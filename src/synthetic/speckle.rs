//! An analytic speckle pattern and its exact rendering onto pixels.
//!
//! The pattern is a seeded sum of isotropic Gaussian speckles on a uniform background,
//!
//! ```text
//! I(X, Y) = b + Σ_k A_k · exp(−((X − X_k)² + (Y − Y_k)²) / R²)
//! ```
//!
//! (the speckle model of Zhou & Goodson 2001, doi:10.1117/1.1387992, used throughout the DIC
//! error literature, e.g. Pan et al. 2006, doi:10.1088/0957-0233/17/6/045). A speckle's
//! diameter is about `2R`.
//!
//! A camera pixel records the mean of the pattern over its square (pixel centres at integer
//! coordinates, so pixel `(i, j)` covers `[i − ½, i + ½] × [j − ½, j + ½]`). Because a Gaussian
//! is separable, that mean is exact for a rigid translation: a product of differences of error
//! functions,
//!
//! ```text
//! ∫∫ exp(−((x−c_x)² + (y−c_y)²)/R²) dx dy = (R√π/2)² · [erf((x₁−c_x)/R) − erf((x₀−c_x)/R)]
//!                                                      · [erf((y₁−c_y)/R) − erf((y₀−c_y)/R)]
//! ```
//!
//! ([`SpecklePattern::render_translated`]). A general deformation `x = X + u(X)` is rendered by
//! mapping each point of the deformed image back through the inverse displacement,
//! `D(x) = I(X(x))`, and integrating over the pixel square by supersampling with an
//! `n × n` Gauss–Legendre product rule ([`SpecklePattern::render_mapped`]); for this smooth
//! pattern the rule converges very fast (n = 5 is accurate to far below 10⁻³ grey levels).
//! Nothing is ever interpolated from another image.
//!
//! Gaussian sensor noise is added separately with [`add_noise`].

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::io::Frame;
use crate::{Error, Result};

/// Beyond this many radii a speckle's contribution (`exp(−16)` ≈ 1e-7 of its amplitude,
/// far below a grey level) is dropped.
const CUTOFF_RADII: f64 = 4.0;

/// How to draw a speckle pattern.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeckleConfig {
    /// Speckle radius `R` in the model `exp(−r²/R²)`, px; the visible diameter is about `2R`
    /// (R = 2.5 gives the common 4–6 px speckles).
    pub radius_px: f64,
    /// Expected number of speckle centres per px² (Poisson-distributed positions).
    pub density_per_px2: f64,
    /// Peak amplitude of one speckle, grey levels; each speckle draws its amplitude uniformly
    /// in `[contrast/2, contrast]`.
    pub contrast: f64,
    /// Uniform background level, grey levels.
    pub background: f64,
    /// Random seed: the same seed gives the same pattern.
    pub seed: u64,
    /// The pattern covers `[−margin, width + margin] × [−margin, height + margin]` of the
    /// reference image, so that displaced images stay textured up to that displacement.
    pub margin_px: f64,
}

impl Default for SpeckleConfig {
    fn default() -> Self {
        SpeckleConfig {
            radius_px: 2.5,
            density_per_px2: 0.04,
            contrast: 120.0,
            background: 30.0,
            seed: 1,
            margin_px: 40.0,
        }
    }
}

impl SpeckleConfig {
    /// Check that the parameters are usable.
    pub fn validate(&self) -> Result<()> {
        if !(self.radius_px.is_finite() && self.radius_px > 0.0) {
            return Err(Error::invalid(
                "radius_px",
                "must be a positive number of pixels",
            ));
        }
        if !(self.density_per_px2.is_finite() && self.density_per_px2 > 0.0) {
            return Err(Error::invalid("density_per_px2", "must be positive"));
        }
        if !(self.contrast.is_finite() && self.background.is_finite()) {
            return Err(Error::invalid("contrast/background", "must be finite"));
        }
        if !(self.margin_px.is_finite() && self.margin_px >= 0.0) {
            return Err(Error::invalid("margin_px", "must be ≥ 0"));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Speckle {
    x: f64,
    y: f64,
    amplitude: f64,
}

/// A drawn speckle pattern over a reference image of a given size.
#[derive(Debug, Clone)]
pub struct SpecklePattern {
    speckles: Vec<Speckle>,
    radius: f64,
    background: f64,
    // Spatial bins for point evaluation: speckle indices per cell.
    cell: f64,
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    bins: Vec<Vec<u32>>,
}

impl SpecklePattern {
    /// Draw a pattern covering a `width × height` reference image (plus the margin).
    pub fn new(width: usize, height: usize, cfg: &SpeckleConfig) -> Result<Self> {
        cfg.validate()?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
        let x0 = -0.5 - cfg.margin_px;
        let y0 = -0.5 - cfg.margin_px;
        let w = width as f64 + 2.0 * cfg.margin_px;
        let h = height as f64 + 2.0 * cfg.margin_px;
        let count = (cfg.density_per_px2 * w * h).round() as usize;
        let speckles: Vec<Speckle> = (0..count)
            .map(|_| Speckle {
                x: x0 + w * rng.random::<f64>(),
                y: y0 + h * rng.random::<f64>(),
                amplitude: cfg.contrast * (0.5 + 0.5 * rng.random::<f64>()),
            })
            .collect();
        let cell = CUTOFF_RADII * cfg.radius_px;
        let nx = (w / cell).ceil() as usize + 1;
        let ny = (h / cell).ceil() as usize + 1;
        let mut bins = vec![Vec::new(); nx * ny];
        for (k, s) in speckles.iter().enumerate() {
            let cx = (((s.x - x0) / cell) as usize).min(nx - 1);
            let cy = (((s.y - y0) / cell) as usize).min(ny - 1);
            bins[cy * nx + cx].push(k as u32);
        }
        Ok(SpecklePattern {
            speckles,
            radius: cfg.radius_px,
            background: cfg.background,
            cell,
            x0,
            y0,
            nx,
            ny,
            bins,
        })
    }

    /// The speckles that can contribute to [`SpecklePattern::intensity`] anywhere within
    /// `radius` of `(x, y)` (pattern units), into `out` (cleared first): for evaluating many
    /// nearby points with [`SpecklePattern::intensity_among`].
    pub fn candidates(&self, x: f64, y: f64, radius: f64, out: &mut Vec<u32>) {
        out.clear();
        let reach = CUTOFF_RADII * self.radius + radius;
        let reach2 = reach * reach;
        let lo_x = ((x - reach - self.x0) / self.cell).floor().max(0.0) as usize;
        let lo_y = ((y - reach - self.y0) / self.cell).floor().max(0.0) as usize;
        let hi_x = (((x + reach - self.x0) / self.cell).floor().max(0.0) as usize).min(self.nx - 1);
        let hi_y = (((y + reach - self.y0) / self.cell).floor().max(0.0) as usize).min(self.ny - 1);
        for by in lo_y..=hi_y {
            for bx in lo_x..=hi_x {
                for &k in &self.bins[by * self.nx + bx] {
                    let s = self.speckles[k as usize];
                    if (x - s.x).powi(2) + (y - s.y).powi(2) < reach2 {
                        out.push(k);
                    }
                }
            }
        }
    }

    /// [`SpecklePattern::intensity`] at `(x, y)` summing only `candidates` (from
    /// [`SpecklePattern::candidates`] around a point within its radius of `(x, y)`): the
    /// same value, since every speckle within the cutoff is among them.
    #[inline]
    pub fn intensity_among(&self, x: f64, y: f64, candidates: &[u32]) -> f64 {
        let inv_r2 = 1.0 / (self.radius * self.radius);
        let cut2 = (CUTOFF_RADII * self.radius).powi(2);
        let mut sum = self.background;
        for &k in candidates {
            let s = self.speckles[k as usize];
            let d2 = (x - s.x).powi(2) + (y - s.y).powi(2);
            if d2 < cut2 {
                sum += s.amplitude * (-d2 * inv_r2).exp();
            }
        }
        sum
    }

    /// The pattern's value at a point of the reference plane (not pixel-integrated).
    pub fn intensity(&self, x: f64, y: f64) -> f64 {
        let inv_r2 = 1.0 / (self.radius * self.radius);
        let cut2 = (CUTOFF_RADII * self.radius).powi(2);
        let cx = ((x - self.x0) / self.cell).floor() as i64;
        let cy = ((y - self.y0) / self.cell).floor() as i64;
        let mut sum = self.background;
        for by in (cy - 1)..=(cy + 1) {
            if by < 0 || by >= self.ny as i64 {
                continue;
            }
            for bx in (cx - 1)..=(cx + 1) {
                if bx < 0 || bx >= self.nx as i64 {
                    continue;
                }
                for &k in &self.bins[by as usize * self.nx + bx as usize] {
                    let s = self.speckles[k as usize];
                    let d2 = (x - s.x).powi(2) + (y - s.y).powi(2);
                    if d2 < cut2 {
                        sum += s.amplitude * (-d2 * inv_r2).exp();
                    }
                }
            }
        }
        sum
    }

    /// Render the pattern rigidly translated by `(u, v)` px — `D(x, y) = I(x − u, y − v)` — as
    /// exact pixel-area means (products of erf differences). `(0, 0)` is the reference image.
    pub fn render_translated(&self, width: usize, height: usize, u: f64, v: f64) -> Frame {
        let mut data = vec![self.background; width * height];
        let r = self.radius;
        let reach = CUTOFF_RADII * r;
        // Mean over a unit interval of exp(−(t−c)²/R²): (R√π/2)[erf((t₁−c)/R) − erf((t₀−c)/R)].
        let k = r * std::f64::consts::PI.sqrt() / 2.0;
        let mut wx = Vec::new();
        let mut wy = Vec::new();
        for s in &self.speckles {
            let cx = s.x + u;
            let cy = s.y + v;
            let i0 = ((cx - reach).floor().max(0.0)) as usize;
            let i1 = (cx + reach).ceil().min(width as f64 - 1.0);
            let j0 = ((cy - reach).floor().max(0.0)) as usize;
            let j1 = (cy + reach).ceil().min(height as f64 - 1.0);
            if i1 < 0.0 || j1 < 0.0 || i0 as f64 > i1 || j0 as f64 > j1 {
                continue;
            }
            let (i1, j1) = (i1 as usize, j1 as usize);
            wx.clear();
            wx.extend((i0..=i1).map(|i| {
                let t = i as f64;
                k * (erf((t + 0.5 - cx) / r) - erf((t - 0.5 - cx) / r))
            }));
            wy.clear();
            wy.extend((j0..=j1).map(|j| {
                let t = j as f64;
                k * (erf((t + 0.5 - cy) / r) - erf((t - 0.5 - cy) / r))
            }));
            for (jj, &fy) in wy.iter().enumerate() {
                let row = (j0 + jj) * width;
                let a = s.amplitude * fy;
                for (ii, &fx) in wx.iter().enumerate() {
                    data[row + i0 + ii] += a * fx;
                }
            }
        }
        to_frame(width, height, &data)
    }

    /// Render a deformed image `D(x) = I(X(x))`, where `inverse(x, y)` returns the reference
    /// point `X` that moved to `(x, y)`. Each pixel is the mean over its square by an
    /// `samples × samples` Gauss–Legendre product rule (`samples` in 1..=8).
    pub fn render_mapped<F>(&self, width: usize, height: usize, samples: usize, inverse: F) -> Frame
    where
        F: Fn(f64, f64) -> (f64, f64),
    {
        let (nodes, weights) = gauss_legendre(samples.clamp(1, 8));
        let mut data = vec![0.0; width * height];
        for j in 0..height {
            for i in 0..width {
                let mut acc = 0.0;
                for (a, wa) in nodes.iter().zip(&weights) {
                    for (b, wb) in nodes.iter().zip(&weights) {
                        let (xr, yr) = inverse(i as f64 + 0.5 * a, j as f64 + 0.5 * b);
                        acc += wa * wb * self.intensity(xr, yr);
                    }
                }
                // Weights sum to 2 per axis on [−1, 1]; the pixel has unit area.
                data[j * width + i] = acc / 4.0;
            }
        }
        to_frame(width, height, &data)
    }
}

fn to_frame(width: usize, height: usize, data: &[f64]) -> Frame {
    Frame {
        width,
        height,
        bit_depth: 16,
        data: data.iter().map(|&v| v as f32).collect(),
    }
}

/// Add independent Gaussian noise of standard deviation `sigma` (grey levels) to every pixel.
pub fn add_noise(frame: &mut Frame, sigma: f64, seed: u64) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    for p in &mut frame.data {
        let n: f64 = rng.sample(StandardNormal);
        *p += (sigma * n) as f32;
    }
}

/// Gauss–Legendre nodes and weights on [−1, 1] by Newton iteration on P_n
/// (Abramowitz & Stegun 25.4.29).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = Vec::with_capacity(n);
    let mut weights = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 1 { x } else { p1 };
            let pm = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (x * pn - pm) / (x * x - 1.0);
            let dx = pn / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        nodes.push(x);
        weights.push(2.0 / ((1.0 - x * x) * dp * dp));
    }
    (nodes, weights)
}

/// The error function to about 1e-14: Maclaurin series for |x| < 2.5, Lentz's continued
/// fraction for erfc beyond (Numerical Recipes 3rd ed., §6.2 and §5.2).
pub fn erf(x: f64) -> f64 {
    let a = x.abs();
    let r = if a < 2.5 {
        // erf x = 2/√π Σ (−1)ⁿ x^(2n+1) / (n! (2n+1))
        let x2 = a * a;
        let mut term = a;
        let mut sum = a;
        let mut n = 0.0;
        loop {
            n += 1.0;
            term *= -x2 / n;
            let t = term / (2.0 * n + 1.0);
            sum += t;
            if t.abs() <= 1e-17 * sum.abs() || n > 200.0 {
                break;
            }
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else if a > 6.0 {
        1.0
    } else {
        // erfc x = exp(−x²)/√π · 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + 2/(x + …)))))
        let tiny = 1e-300;
        let mut f = a;
        let mut c = a;
        let mut d = 0.0;
        for k in 1..200 {
            let an = k as f64 / 2.0;
            d = a + an * d;
            d = if d.abs() < tiny { 1.0 / tiny } else { 1.0 / d };
            c = a + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            let delta = c * d;
            f *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (-a * a).exp() / (std::f64::consts::PI.sqrt() * f)
    };
    if x < 0.0 {
        -r
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intensity_among_candidates_equals_intensity() {
        let p = SpecklePattern::new(60, 40, &SpeckleConfig::default()).unwrap();
        let mut c = Vec::new();
        for i in 0..30 {
            let (x, y) = (1.7 * i as f64, 0.9 * i as f64 + 3.0);
            p.candidates(x, y, 1.0, &mut c);
            for (dx, dy) in [(0.0, 0.0), (0.7, -0.7), (-1.0, 0.0)] {
                let a = p.intensity(x + dx, y + dy);
                let b = p.intensity_among(x + dx, y + dy, &c);
                assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0), "{a} vs {b}");
            }
        }
    }

    #[test]
    fn erf_matches_tabulated_values() {
        // Abramowitz & Stegun table 7.1 and high-precision references.
        let cases = [
            (0.0, 0.0),
            (0.5, 0.520_499_877_813_046_5),
            (1.0, 0.842_700_792_949_714_9),
            (2.0, 0.995_322_265_018_952_7),
            (2.5, 0.999_593_047_982_555),
            (3.0, 0.999_977_909_503_001_4),
            (4.0, 0.999_999_984_582_742_1),
        ];
        for (x, want) in cases {
            assert!(
                (erf(x) - want).abs() < 1e-13,
                "erf({x}) = {} want {want}",
                erf(x)
            );
            assert!((erf(-x) + want).abs() < 1e-13);
        }
    }

    #[test]
    fn gauss_legendre_integrates_polynomials() {
        let (x, w) = gauss_legendre(5);
        // Exact up to degree 9: ∫ x⁸ dx over [−1, 1] = 2/9.
        let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(8)).sum();
        assert!((s - 2.0 / 9.0).abs() < 1e-14);
    }

    #[test]
    fn exact_and_supersampled_renderings_agree() {
        let cfg = SpeckleConfig::default();
        let p = SpecklePattern::new(32, 24, &cfg).expect("pattern");
        let exact = p.render_translated(32, 24, 0.3, -0.2);
        let sampled = p.render_mapped(32, 24, 6, |x, y| (x - 0.3, y + 0.2));
        let max = exact
            .data
            .iter()
            .zip(&sampled.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        // 6-point Gauss–Legendre on a Gaussian of width 2.5 px: error far below 1e-3 grey levels.
        assert!(max < 1e-3, "max difference {max}");
    }
}
