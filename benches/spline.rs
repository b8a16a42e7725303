//! Throughput of the smoothing spline on study-like records (128 samples at 100 ns), as the
//! full-field pipeline uses it: one workspace reused across records.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use shockdic::kinematics::{
    smooth_into, smooth_many_into, Smoothing, SplineConfig, SplineWorkspace,
};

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
    // 63 records: a multiple of three for the side-by-side group.
    let records: Vec<_> = (0..63).map(record).collect();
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
    // The three displacement components of a point, as `process` fits them: side by side.
    let cfg = SplineConfig::default();
    group.bench_function("gcv_three_side_by_side", |b| {
        let mut ws = SplineWorkspace::new();
        let mut v = [vec![0.0; 128], vec![0.0; 128], vec![0.0; 128]];
        let mut r = [vec![0.0; 128], vec![0.0; 128], vec![0.0; 128]];
        b.iter(|| {
            for k in records.chunks_exact(3) {
                let [v0, v1, v2] = &mut v;
                let [r0, r1, r2] = &mut r;
                let out = smooth_many_into(
                    &k[0].0,
                    [&k[0].1, &k[1].1, &k[2].1],
                    None,
                    [&cfg, &cfg, &cfg],
                    &mut ws,
                    [v0, v1, v2],
                    [r0, r1, r2],
                );
                for o in out {
                    o.expect("spline");
                }
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
