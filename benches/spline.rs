//! Throughput of the smoothing spline on study-like records (128 samples at 100 ns), as the
//! full-field pipeline uses it: one workspace reused across records.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use shockdic::kinematics::{smooth_into, Smoothing, SplineConfig, SplineWorkspace};

fn record(k: usize) -> (Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..128).map(|i| i as f64 * 100e-9).collect();
    let y = t
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let u = (x - 3e-6) / 0.33e-6;
            let w = 746.0 * 0.33e-6 * (u.max(0.0) + (-(u.abs())).exp() * 0.5);
            // Deterministic pseudo-noise of ~2 µm.
            w + 2e-6 * (((i * 7919 + k * 104729) % 1000) as f64 / 500.0 - 1.0)
        })
        .collect();
    (t, y)
}

fn bench(c: &mut Criterion) {
    let records: Vec<_> = (0..64).map(record).collect();
    let mut group = c.benchmark_group("spline_128_samples");
    group.throughput(Throughput::Elements(records.len() as u64));
    for (name, smoothing) in [
        ("gcv", Smoothing::Gcv),
        ("fixed_lambda", Smoothing::Fixed(1e-21)),
    ] {
        let cfg = SplineConfig {
            smoothing,
            ..SplineConfig::default()
        };
        group.bench_function(name, |b| {
            let mut ws = SplineWorkspace::new();
            let (mut v, mut r) = (vec![0.0; 128], vec![0.0; 128]);
            b.iter(|| {
                for (t, y) in &records {
                    smooth_into(t, y, None, &cfg, &mut ws, &mut v, &mut r).expect("spline");
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
