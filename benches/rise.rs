//! Per-record cost of the rise estimator on study-like records (128 samples at 100 ns, erf rise
//! of 600 ns, 1 % noise), as the report runs it on every DIC point: plateau search and rise.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use shockdic::metrics::{estimate_rise, find_plateau, PlateauConfig};

fn records(count: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let noise = Normal::new(0.0, 7.46).expect("sigma");
    (0..count)
        .map(|k| {
            let t: Vec<f64> = (0..128).map(|i| i as f64 * 100e-9).collect();
            // Centre 2.3 µs plus a sub-sample shift per record; s = 600 ns / 2.563.
            let (tm, s) = (2.3e-6 + (k % 10) as f64 * 10e-9, 600e-9 / 2.563_103);
            let v = t
                .iter()
                .map(|&x| {
                    373.0 * (1.0 + libm::erf((x - tm) / (std::f64::consts::SQRT_2 * s)))
                        + noise.sample(&mut rng)
                })
                .collect();
            (t, v)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let recs = records(64);
    let plateaus: Vec<_> = recs
        .iter()
        .map(|(t, v)| find_plateau(t, v, &PlateauConfig::default()).expect("plateau"))
        .collect();
    let mut group = c.benchmark_group("rise_128_samples");
    group.throughput(Throughput::Elements(recs.len() as u64));
    group.bench_function("estimate_rise", |b| {
        b.iter(|| {
            for ((t, v), p) in recs.iter().zip(&plateaus) {
                std::hint::black_box(estimate_rise(t, v, p).expect("rise"));
            }
        })
    });
    group.bench_function("find_plateau_and_estimate_rise", |b| {
        b.iter(|| {
            for (t, v) in &recs {
                let p = find_plateau(t, v, &PlateauConfig::default()).expect("plateau");
                std::hint::black_box(estimate_rise(t, v, &p).expect("rise"));
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
