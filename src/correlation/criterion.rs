//! The matching criterion and the noise level it is judged against.
//!
//! Zero-normalised sum of squared differences between the reference subset `f` and the warped
//! deformed subset `g` (Pan, Xie & Wang 2010, "Equivalence of digital image correlation
//! criteria for pattern matching", Appl. Opt. 49(28), 5501, doi:10.1364/AO.49.005501, eq. 10):
//!
//! ```text
//! C_ZNSSD = Σ [ (f_i − f̄)/Δf − (g_i − ḡ)/Δg ]²,   Δf = √Σ(f_i − f̄)²,  Δg = √Σ(g_i − ḡ)²
//!         = 2 (1 − C_ZNCC)
//! ```
//!
//! It is insensitive to an affine change of intensity `g = a f + b` between the frames.
//! IC-GN minimises ZNSSD; points report the equivalent ZNCC (1 = perfect match).

use crate::io::Frame;

/// ZNCC from the criterion's sums: `Σ(f−f̄)(g−ḡ)`, `Δf`, `Δg`.
#[inline]
pub fn zncc(cross: f64, delta_f: f64, delta_g: f64) -> f64 {
    let d = delta_f * delta_g;
    if d > 0.0 {
        cross / d
    } else {
        0.0
    }
}

/// ZNSSD equivalent to a ZNCC value: `2 (1 − ZNCC)`.
#[inline]
pub fn znssd_from_zncc(zncc: f64) -> f64 {
    2.0 * (1.0 - zncc)
}

/// Robust estimate of the standard deviation of additive white noise in a frame, grey
/// levels: the median absolute value of the finest diagonal Haar wavelet coefficients divided by
/// 0.6745 (Donoho & Johnstone 1994, "Ideal spatial adaptation by wavelet shrinkage",
/// Biometrika 81(3), 425, doi:10.1093/biomet/81.3.425, §4.2). Texture leaks into the diagonal
/// band, so on a strongly textured frame this overestimates the noise (the safe side for a
/// low-texture test). Never below the quantisation floor `1/√12` grey levels.
pub fn estimate_noise_sigma(frame: &Frame) -> f64 {
    let (w, h) = (frame.width, frame.height);
    let mut d: Vec<f32> = Vec::with_capacity((w / 2) * (h / 2));
    for j in (0..h.saturating_sub(1)).step_by(2) {
        for i in (0..w.saturating_sub(1)).step_by(2) {
            let a = frame.get(i, j);
            let b = frame.get(i + 1, j);
            let c = frame.get(i, j + 1);
            let e = frame.get(i + 1, j + 1);
            d.push((0.5 * (a - b - c + e)).abs());
        }
    }
    let floor = 1.0 / 12f64.sqrt();
    if d.is_empty() {
        return floor;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f32::total_cmp);
    (*m as f64 / 0.6745).max(floor)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn znssd_and_zncc_are_equivalent() {
        assert_eq!(znssd_from_zncc(1.0), 0.0);
        assert_eq!(znssd_from_zncc(-1.0), 4.0);
        assert_eq!(zncc(2.0, 1.0, 2.0), 1.0);
        assert_eq!(zncc(1.0, 0.0, 2.0), 0.0);
    }

    #[test]
    fn noise_estimate_of_pure_noise() {
        // A flat frame with a deterministic pseudo-random ±σ pattern (σ = 3): the Haar
        // estimate of a two-valued noise is not exactly σ, so only a loose check.
        let mut f = Frame::zeros(64, 64, 8);
        let mut s: u64 = 12345;
        let mut sum2 = 0.0;
        for p in f.data.iter_mut() {
            // Sum of 12 uniforms − 6 ≈ N(0, 1).
            let mut acc = 0.0;
            for _ in 0..12 {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                acc += (s >> 11) as f64 / (1u64 << 53) as f64;
            }
            let n = 3.0 * (acc - 6.0);
            sum2 += n * n;
            *p = 100.0 + n as f32;
        }
        let truth = (sum2 / 4096.0).sqrt();
        let est = estimate_noise_sigma(&f);
        assert!(
            (est - truth).abs() < 0.15 * truth,
            "est {est} truth {truth}"
        );
    }
}
