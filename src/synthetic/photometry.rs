//! From irradiance to grey levels: the sensor side of the renderer.
//!
//! The renderer integrates the scene's irradiance over each pixel's area (supersampling);
//! this module then applies, in order:
//! 1. a Gaussian point-spread function of standard deviation `psf_sigma_px` (separable
//!    convolution, kernel truncated at 4σ, edges clamped) — the optics' blur, applied to the
//!    pixel-integrated image, which for σ ≳ 0.3 px is equivalent to blurring the irradiance
//!    before integration to well under the noise;
//! 2. vignetting, a radial fall-off `1 − vignetting · (r / r_corner)²` about the image centre;
//! 3. Poisson–Gaussian noise: with the mean level μ in grey levels, photo-electron shot noise
//!    of variance `a μ` and read noise of variance `b`, where `a` and `b` are set so that the
//!    total standard deviation at mid-scale is `noise_rel × full scale` and a fraction
//!    `read_noise_fraction` of that variance is read noise (Foi et al., *Practical
//!    Poissonian–Gaussian noise modeling*, IEEE TIP 17, 2008);
//! 4. rounding to integers and clamping to `0 … 2^bit_depth − 1`.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal, Poisson};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::io::Frame;

/// Sensor settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorConfig {
    /// Bits per pixel (8 … 16).
    pub bit_depth: u8,
    /// PSF standard deviation, px (0: none).
    pub psf_sigma_px: f64,
    /// Relative fall-off at the image corners (0: none).
    pub vignetting: f64,
    /// Total noise standard deviation at mid-scale, as a fraction of full scale.
    pub noise_rel: f64,
    /// Fraction of the mid-scale noise variance that is read noise (the rest is shot noise).
    pub read_noise_fraction: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            bit_depth: 10,
            psf_sigma_px: 0.5,
            vignetting: 0.0,
            noise_rel: 0.01,
            read_noise_fraction: 0.3,
        }
    }
}

impl SensorConfig {
    /// Check the settings.
    pub fn validate(&self) -> Result<()> {
        if !(8..=16).contains(&self.bit_depth) {
            return Err(Error::invalid(
                "bit_depth",
                format!("must be 8 … 16, got {}", self.bit_depth),
            ));
        }
        if !(self.psf_sigma_px.is_finite() && self.psf_sigma_px >= 0.0 && self.psf_sigma_px < 20.0)
        {
            return Err(Error::invalid(
                "psf_sigma_px",
                format!("must be in [0, 20) px, got {}", self.psf_sigma_px),
            ));
        }
        if !(self.vignetting.is_finite() && (0.0..1.0).contains(&self.vignetting)) {
            return Err(Error::invalid(
                "vignetting",
                format!("must be in [0, 1), got {}", self.vignetting),
            ));
        }
        if !(self.noise_rel.is_finite() && (0.0..0.5).contains(&self.noise_rel)) {
            return Err(Error::invalid(
                "noise_rel",
                format!("must be in [0, 0.5), got {}", self.noise_rel),
            ));
        }
        if !(0.0..=1.0).contains(&self.read_noise_fraction) {
            return Err(Error::invalid("read_noise_fraction", "must be in [0, 1]"));
        }
        Ok(())
    }

    /// Full-scale grey level `2^b − 1`.
    pub fn full_scale(&self) -> f64 {
        ((1u32 << self.bit_depth) - 1) as f64
    }

    /// Noise model `σ²(μ) = a μ + b` in grey levels²: returns `(a, b)`.
    pub fn noise_model(&self) -> (f64, f64) {
        let fs = self.full_scale();
        let var_mid = (self.noise_rel * fs).powi(2);
        let b = self.read_noise_fraction * var_mid;
        let a = (1.0 - self.read_noise_fraction) * var_mid / (0.5 * fs);
        (a, b)
    }
}

/// Separable Gaussian blur in place (σ in px; edges clamped).
pub fn gaussian_blur(img: &mut [f64], width: usize, height: usize, sigma: f64) {
    gaussian_blur_truncated(img, width, height, sigma, 4.0, false);
}

/// [`gaussian_blur`] with the kernel cut at `radius_sigmas` σ (rounded up to whole pixels):
/// a horizontal pass, then a vertical one; nothing for σ ≤ 0. `parallel` runs the rows of
/// each pass in parallel (for one image at a time; the frames, rendered side by side, blur
/// serially).
pub(crate) fn gaussian_blur_truncated(
    img: &mut [f64],
    width: usize,
    height: usize,
    sigma: f64,
    radius_sigmas: f64,
    parallel: bool,
) {
    if sigma <= 0.0 || width == 0 {
        return;
    }
    let r = (radius_sigmas * sigma).ceil() as isize;
    let mut k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    let (w, h) = (width, height);
    // Row `y` of one pass, along x (from the image) or along y (from the first pass).
    let pass = |src: &[f64], y: usize, row: &mut [f64], along_y: bool| {
        for (x, out) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (j, kv) in k.iter().enumerate() {
                acc += kv
                    * if along_y {
                        let yy = (y as isize + j as isize - r).clamp(0, h as isize - 1) as usize;
                        src[yy * w + x]
                    } else {
                        let xx = (x as isize + j as isize - r).clamp(0, w as isize - 1) as usize;
                        src[y * w + xx]
                    };
            }
            *out = acc;
        }
    };
    let mut tmp = vec![0.0; img.len()];
    if parallel {
        let src: &[f64] = img;
        tmp.par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| pass(src, y, row, false));
        img.par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| pass(&tmp, y, row, true));
    } else {
        let src: &[f64] = img;
        tmp.chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| pass(src, y, row, false));
        img.chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| pass(&tmp, y, row, true));
    }
}

/// Turn an irradiance image (grey levels before noise, row-major) into a quantised frame.
/// `seed` fixes the noise: the same seed gives the same frame.
pub fn expose(
    irradiance: &[f64],
    width: usize,
    height: usize,
    cfg: &SensorConfig,
    seed: u64,
) -> Result<Frame> {
    cfg.validate()?;
    if irradiance.len() != width * height {
        return Err(Error::invalid(
            "irradiance",
            "size differs from width × height",
        ));
    }
    let mut img = irradiance.to_vec();
    gaussian_blur(&mut img, width, height, cfg.psf_sigma_px);
    let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let r2c = cx * cx + cy * cy;
    let fs = cfg.full_scale();
    let (a, b) = cfg.noise_model();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let read = if b > 0.0 {
        Some(Normal::new(0.0, b.sqrt()).map_err(|e| Error::invalid("noise", e.to_string()))?)
    } else {
        None
    };
    let mut data = Vec::with_capacity(img.len());
    for (i, &v) in img.iter().enumerate() {
        let (x, y) = ((i % width) as f64, (i / width) as f64);
        let vig = 1.0 - cfg.vignetting * ((x - cx).powi(2) + (y - cy).powi(2)) / r2c.max(1e-12);
        let mu = (v * vig).max(0.0);
        let mut level = mu;
        if a > 0.0 && mu > 0.0 {
            // Shot noise: μ/a photo-electrons, each worth a grey levels.
            let electrons = mu / a;
            let n = if electrons > 1e7 {
                electrons
                    + electrons.sqrt()
                        * Normal::new(0.0, 1.0)
                            .map_err(|e| Error::invalid("noise", e.to_string()))?
                            .sample(&mut rng)
            } else {
                Poisson::new(electrons)
                    .map_err(|e| Error::invalid("noise", e.to_string()))?
                    .sample(&mut rng)
            };
            level = n * a;
        }
        if let Some(r) = &read {
            level += r.sample(&mut rng);
        }
        data.push(level.round().clamp(0.0, fs) as f32);
    }
    Ok(Frame {
        width,
        height,
        bit_depth: cfg.bit_depth,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_preserves_a_constant_and_the_mean() {
        let (w, h) = (40, 30);
        let mut img = vec![100.0; w * h];
        gaussian_blur(&mut img, w, h, 1.3);
        assert!(img.iter().all(|v| (v - 100.0).abs() < 1e-9));
        let mut spot = vec![0.0; w * h];
        spot[15 * w + 20] = 1.0;
        gaussian_blur(&mut spot, w, h, 1.0);
        let s: f64 = spot.iter().sum();
        assert!((s - 1.0).abs() < 1e-9);
        // Second moment of the blurred spot = σ² per axis.
        let m2: f64 = spot
            .iter()
            .enumerate()
            .map(|(i, v)| v * ((i % w) as f64 - 20.0).powi(2))
            .sum();
        assert!((m2 - 1.0).abs() < 1e-3, "{m2}");
    }
}
