//! Issue 15's study-scale mesoscale statistics: 374 × 224 = 83,776 points × 128 frames (the
//! study's DIC grid and record), erf rises with spread arrivals and levels, noise, a filtered
//! copy and in-plane motion. The whole `report` must run in ≤ 10 s on 2 cores; this measures
//! `meso::analyze` and its parts on rayon's global pool.
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use shockdic::meso::{
    analyze, heterogeneity, point_traces, transverse, Fields, MesoConfig, VelocityField,
};
use shockdic::metrics::{self, MetricsConfig};

fn study_field(nx: usize, ny: usize, nt: usize) -> Fields {
    let np = nx * ny;
    let t: Vec<f64> = (0..nt).map(|i| i as f64 * 50e-9).collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(15);
    let arrive = Normal::new(2.5e-6, 60e-9).expect("normal");
    let level = Normal::new(450.0, 30.0).expect("normal");
    let pts: Vec<(f64, f64, f64, f64)> = (0..np)
        .map(|_| {
            let th: f64 = StandardNormal.sample(&mut rng);
            (
                arrive.sample(&mut rng),
                level.sample(&mut rng),
                th.cos(),
                th.sin(),
            )
        })
        .collect();
    let s = 500e-9 / (2.0 * 1.281_551_565_544_600_4);
    let n = nt * np;
    let (mut vz, mut vzf, mut vx, mut vy) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for &x in &t {
        for &(a, h, c, sn) in &pts {
            let tm = a + 1.281_551_565_544_600_4 * s;
            let clean = 0.5 * h * (1.0 + libm::erf((x - tm) / (std::f64::consts::SQRT_2 * s)));
            let e: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
            vz.push(clean + 5.0 * e[0]);
            vzf.push(clean + 1.5 * e[1]);
            vx.push(0.03 * clean * c + 1.5 * e[2]);
            vy.push(0.03 * clean * sn + 1.5 * e[3]);
        }
    }
    Fields {
        valid: vec![true; n],
        t_s: t,
        grid: [ny, nx],
        x_m: (0..np).map(|p| (p % nx) as f64 * 68e-6).collect(),
        y_m: (0..np).map(|p| (p / nx) as f64 * 68e-6).collect(),
        vz_mps: vz,
        vz_filtered_mps: Some(vzf),
        vx_mps: Some(vx),
        vy_mps: Some(vy),
    }
}

fn bench(c: &mut Criterion) {
    let fields = study_field(374, 224, 128);
    let np = fields.points();
    let profile: Vec<f64> = (0..fields.frames())
        .map(|f| fields.vz_mps[f * np..(f + 1) * np].iter().sum::<f64>() / np as f64)
        .collect();
    let m = metrics::analyze(&fields.t_s, &profile, &MetricsConfig::new(7e-3, 1400.0))
        .expect("macroscale metrics");
    let cfg = MesoConfig::default();
    let times = [2.3e-6, 2.5e-6, 2.8e-6, 4.5e-6];
    let mut group = c.benchmark_group("meso_83776x128");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    group.bench_function("analyze", |b| {
        b.iter(|| analyze(&fields, &fields.t_s, &profile, &m, &cfg).expect("analyze"))
    });
    group.bench_function("point_traces", |b| {
        b.iter(|| {
            point_traces(&fields, VelocityField::VzFiltered, m.hugoniot_ufs_mps, &cfg)
                .expect("traces")
        })
    });
    group.bench_function("heterogeneity_raw_and_filtered", |b| {
        b.iter(|| {
            (
                heterogeneity(&fields, VelocityField::Vz).expect("raw"),
                heterogeneity(&fields, VelocityField::VzFiltered).expect("filtered"),
            )
        })
    });
    group.bench_function("transverse", |b| {
        b.iter(|| {
            transverse(
                &fields,
                &times,
                (m.plateau.start_s, m.plateau.end_s),
                m.hugoniot_ufs_mps,
                2e-3,
            )
            .expect("transverse")
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
