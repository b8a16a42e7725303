//! Render a 400×250 speckle pair for timing `shockdic correlate` (and other DIC codes) on
//! noisy images: the reference and the deformed frame as 16-bit TIFFs.
//!
//! ```sh
//! cargo run --release --example correlation_pair -- OUTDIR [NOISE_PERCENT] [U V] [STRAIN]
//! shockdic correlate OUTDIR/ref.tif OUTDIR/def.tif --subset 21 --step 1 -o field.csv
//! ```
//!
//! The deformed frame is the pattern moved by `(U, V)` px (default 0.3, 0.7) and, with
//! `STRAIN` (default 0), stretched by that fraction in x about the frame centre. Both frames
//! get independent Gaussian noise of `NOISE_PERCENT` (default 2) % of 255 grey levels (an 8-bit
//! full scale; the pattern's background is 30 and its speckles 60–120 levels high): 2 % gives
//! the ≈ 3 IC-GN iterations per point of the pair timed against OpenCorr in BENCHMARKS.md.
use std::path::PathBuf;

use shockdic::io::write_frame_tiff;
use shockdic::synthetic::speckle::{add_noise, SpeckleConfig, SpecklePattern};

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = a.first().map(PathBuf::from) else {
        anyhow::bail!("usage: correlation_pair OUTDIR [NOISE_PERCENT] [U V] [STRAIN]");
    };
    let num = |i: usize, d: f64| -> anyhow::Result<f64> {
        Ok(a.get(i).map_or(Ok(d), |s| s.parse::<f64>())?)
    };
    let (noise, u, v, strain) = (num(1, 2.0)?, num(2, 0.3)?, num(3, 0.7)?, num(4, 0.0)?);
    let (w, h) = (400, 250);
    let cfg = SpeckleConfig::default();
    let pat = SpecklePattern::new(w, h, &cfg)?;
    let mut reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut deformed = if strain == 0.0 {
        pat.render_translated(w, h, u, v)
    } else {
        let xc = (w as f64 - 1.0) / 2.0;
        pat.render_mapped(w, h, 4, |x, y| (xc + (x - u - xc) / (1.0 + strain), y - v))
    };
    let sigma = noise / 100.0 * 255.0;
    add_noise(&mut reference, sigma, 11);
    add_noise(&mut deformed, sigma, 12);
    std::fs::create_dir_all(&dir)?;
    write_frame_tiff(dir.join("ref.tif"), &reference)?;
    write_frame_tiff(dir.join("def.tif"), &deformed)?;
    println!(
        "{w}x{h} px pair, u = {u} px, v = {v} px, strain {strain}, noise σ = {sigma:.2} grey levels \
         ({noise} % of 255) -> {}",
        dir.display()
    );
    Ok(())
}
