//! Grind time of the 2-D solver: wall time per zone per step of a mesoscale scene
//! (Al flyer on PMMA with 23 % SLG beads, elastic–plastic, 20 µm zones), on one and two
//! threads. Criterion reports the time per run; the grind time is that divided by
//! `zones × steps`, printed once per configuration.

use criterion::{criterion_group, criterion_main, Criterion};
use shockdic::solver::scene::Scene;
use shockdic::solver::{simulate, RunOptions};

/// The benchmark scene, shared with `shockdic bench`.
const SCENE: &str = include_str!("../synthetic/bench.toml");

fn grind(c: &mut Criterion) {
    let scene = Scene::from_toml_str(SCENE).expect("scene");
    let mut g = c.benchmark_group("solver_grind");
    g.sample_size(10);
    for threads in [1usize, 2] {
        let opts = RunOptions {
            show_progress: false,
            threads: Some(threads),
        };
        let r = simulate(&scene, &opts).expect("run");
        let zones = r.summary.nx * (r.summary.flyer_rows + r.summary.target_rows);
        let steps = r.summary.steps;
        eprintln!(
            "threads {threads}: {zones} zones x {steps} steps, grind {:.1} ns/zone-step (single run)",
            r.summary.grind_ns_per_zone_step
        );
        g.bench_function(
            format!("meso_{zones}zones_{steps}steps_threads{threads}"),
            |b| b.iter(|| simulate(&scene, &opts).expect("run")),
        );
    }
    g.finish();
}

criterion_group!(benches, grind);
criterion_main!(benches);
