//! Rendering speed of the synthetic experiment at study scale: one 400×250 frame with 4×4
//! Gauss–Legendre supersampling of an erf plane wave with random arrival and transverse
//! fields. The issue's goal, 2 cameras × 128 frames in ≤ 30 s on two cores, is 256 of these
//! frames: multiply the time per frame by 256.
use criterion::{criterion_group, criterion_main, Criterion};
use shockdic::synthetic::experiment::Experiment;
use shockdic::synthetic::render::CameraRays;

const SCENE: &str = r#"
[cameras]
count = 2
supersample = 4
[frames]
count = 128
interval_s = 100e-9
[motion]
source = "plane_wave"
plateau_mps = 746.0
arrival_time_s = 6e-6
rise_time_s = 600e-9
arrival_spread_s = 50e-9
transverse_rms_mps = 10.0
"#;

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("shockdic-bench-synth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("scene.toml");
    std::fs::write(&path, SCENE).expect("scene");
    let (exp, _) = Experiment::from_file(&path, false).expect("experiment");
    let rays = CameraRays::new(&exp.rig[1], 4).expect("rays");
    let mut group = c.benchmark_group("synth_400x250_ss4");
    group.sample_size(10);
    group.bench_function("frame_during_rise", |b| {
        b.iter(|| exp.render_frame(&rays, 1, 62).expect("frame"))
    });
    group.bench_function("camera_rays", |b| {
        b.iter(|| CameraRays::new(&exp.rig[0], 4).expect("rays"))
    });
    group.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, bench);
criterion_main!(benches);
