//! Where the time goes when part of a sequence cannot be correlated: a 400×250 reference and
//! two later frames (both cameras' stand-ins) in which a 100×80 px patch has decorrelated (a
//! different speckle pattern, as a spalled or smoke-covered region), the rest moved by
//! (0.3, 0.7) px with 2 % noise (of 255 levels). The first frame is correlated from FFT-CC
//! seeds, the second as `process` does: both frames against one prepared reference, seeded
//! from the first's fields (`correlate_prepared_pair`).
//!
//! ```sh
//! cargo run --release --example correlation_failing
//! valgrind --tool=callgrind --toggle-collect='*correlate_prepared_pair*' \
//!     target/release/examples/correlation_failing
//! ```
use std::time::Instant;

use shockdic::correlation::{
    correlate_prepared, correlate_prepared_pair, CorrelationConfig, Field, PointStatus,
    PreparedReference,
};
use shockdic::io::Frame;
use shockdic::synthetic::speckle::{add_noise, SpeckleConfig, SpecklePattern};

fn frame(pat: &SpecklePattern, other: &SpecklePattern, u: f64, v: f64, seed: u64) -> Frame {
    let (w, h) = (400, 250);
    let mut f = pat.render_translated(w, h, u, v);
    let g = other.render_translated(w, h, u, v);
    for j in 120..200 {
        for i in 200..300 {
            f.data[j * w + i] = g.data[j * w + i];
        }
    }
    add_noise(&mut f, 5.1, seed);
    f
}

fn summary(name: &str, f: &Field, secs: f64) {
    let mut counts = std::collections::BTreeMap::new();
    let mut iters_all = 0u64;
    for p in &f.points {
        *counts.entry(format!("{}", p.status)).or_insert(0usize) += 1;
        iters_all += p.iterations as u64;
    }
    let failed: u64 = f
        .points
        .iter()
        .filter(|p| p.status != PointStatus::Converged)
        .map(|p| p.iterations as u64)
        .sum();
    println!(
        "{name}: {:.3} s, {} points, {:.2} iterations per valid point, {iters_all} iterations in all \
         ({failed} at failed points), {counts:?}",
        secs,
        f.points.len(),
        f.mean_iterations()
    );
}

fn main() -> anyhow::Result<()> {
    let (w, h) = (400, 250);
    let pat = SpecklePattern::new(w, h, &SpeckleConfig::default())?;
    let other = SpecklePattern::new(
        w,
        h,
        &SpeckleConfig {
            seed: 99,
            ..SpeckleConfig::default()
        },
    )?;
    let mut reference = pat.render_translated(w, h, 0.0, 0.0);
    add_noise(&mut reference, 5.1, 1);
    let f1 = frame(&pat, &other, 0.3, 0.7, 2);
    let f2 = frame(&pat, &other, 0.35, 0.75, 3);
    let cfg = CorrelationConfig {
        threads: 1,
        ..CorrelationConfig::default()
    };
    let prepared = PreparedReference::new(&reference, &cfg)?;
    let t = Instant::now();
    let first = correlate_prepared(&prepared, &f1, &cfg, None)?;
    summary("frame 1 (FFT-CC seeds)", &first, t.elapsed().as_secs_f64());
    let t = Instant::now();
    let [a, b] = correlate_prepared_pair(&prepared, [&f2, &f2], &cfg, [&first, &first])?;
    let secs = t.elapsed().as_secs_f64();
    summary("frame 2, camera 0 (seeded pair)", &a, secs);
    summary("frame 2, camera 1 (seeded pair)", &b, secs);
    Ok(())
}
