//! Throughput of the correlation engine: subset 21 px, step 1 px, on a 400×250 rendered pair,
//! with 1 and 2 threads. Criterion reports points/s (the "elements" throughput); the iterations
//! per point and the valid fraction are printed once. A second group times the 1 %-noise
//! subpixel pair (`correlate_400x250_noise1pct_subset21_step1`).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use shockdic::correlation::{correlate, CorrelationConfig};
use shockdic::synthetic::speckle::{add_noise, SpeckleConfig, SpecklePattern};

fn bench(c: &mut Criterion) {
    let (w, h) = (400, 250);
    let pat = SpecklePattern::new(w, h, &SpeckleConfig::default()).expect("pattern");
    let mut reference = pat.render_translated(w, h, 0.0, 0.0);
    // A mild affine field: 2.3 px, −1.1 px plus 0.2 % and 0.1 % strain.
    let mut deformed = pat.render_mapped(w, h, 3, |x, y| ((x - 2.3) / 1.002, (y + 1.1) / 1.001));
    add_noise(&mut reference, 1.0, 1);
    add_noise(&mut deformed, 1.0, 2);
    let mut cfg = CorrelationConfig::default();
    let probe = correlate(&reference, &deformed, &cfg).expect("correlate");
    let points = probe.points.len();
    eprintln!(
        "correlation bench: {points} points, {:.2} % valid, {:.3} IC-GN iterations per valid point",
        100.0 * probe.valid_count() as f64 / points as f64,
        probe.mean_iterations()
    );
    // On a shared machine wall-clock throughput depends on the other jobs; the process CPU time
    // gives the per-core rate (Linux: utime + stime from /proc, in 1/100 s).
    if let Some(t0) = cpu_seconds() {
        cfg.threads = 1;
        let runs = 3;
        for _ in 0..runs {
            black_box(correlate(&reference, &deformed, &cfg).expect("correlate"));
        }
        if let Some(t1) = cpu_seconds() {
            eprintln!(
                "correlation bench: {:.0} points per CPU-second (1 thread, {runs} runs)",
                (runs * points) as f64 / (t1 - t0).max(1e-9)
            );
        }
    }
    let mut g = c.benchmark_group("correlate_400x250_subset21_step1");
    g.throughput(Throughput::Elements(points as u64));
    g.sample_size(10);
    for threads in [1usize, 2] {
        cfg.threads = threads;
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| black_box(correlate(&reference, &deformed, &cfg).expect("correlate")))
        });
    }
    g.finish();
    noisy(c);
}

/// The pair timed against OpenCorr (BENCHMARKS.md) at 1 % noise: a (0.3, 0.7) px translation,
/// σ = 2.55 grey levels (1 % of 255) in both frames, as `examples/correlation_pair.rs` renders it.
fn noisy(c: &mut Criterion) {
    let (w, h) = (400, 250);
    let pat = SpecklePattern::new(w, h, &SpeckleConfig::default()).expect("pattern");
    let mut reference = pat.render_translated(w, h, 0.0, 0.0);
    let mut deformed = pat.render_translated(w, h, 0.3, 0.7);
    add_noise(&mut reference, 2.55, 11);
    add_noise(&mut deformed, 2.55, 12);
    let mut cfg = CorrelationConfig::default();
    let probe = correlate(&reference, &deformed, &cfg).expect("correlate");
    let points = probe.points.len();
    eprintln!(
        "correlation bench, 1 % noise: {points} points, {:.2} % valid, {:.3} IC-GN iterations per valid point",
        100.0 * probe.valid_count() as f64 / points as f64,
        probe.mean_iterations()
    );
    let mut g = c.benchmark_group("correlate_400x250_noise1pct_subset21_step1");
    g.throughput(Throughput::Elements(points as u64));
    g.sample_size(10);
    for threads in [1usize, 2] {
        cfg.threads = threads;
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| black_box(correlate(&reference, &deformed, &cfg).expect("correlate")))
        });
    }
    g.finish();
}

fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let f: Vec<&str> = s.rsplit(')').next()?.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

criterion_group!(benches, bench);
criterion_main!(benches);
