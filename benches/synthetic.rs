//! Rendering speed of the synthetic experiment at study scale: 400×250 frames with 4×4
//! Gauss–Legendre supersampling of an erf plane wave (arrival at 6 µs, frames from 0 to
//! 12.7 µs) with random arrival and transverse fields. First the issue's whole workload —
//! `shockdic synth` of 2 cameras × 128 frames, timed once — then criterion's timing of one
//! frame during the rise and of the camera-ray set-up.
use criterion::{criterion_group, Criterion};
use shockdic::synthetic::experiment::{synth_file, Experiment, SynthOptions};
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

fn whole_run() {
    let dir = std::env::temp_dir().join(format!("shockdic-bench-synth-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("scene.toml");
    std::fs::write(&path, SCENE).expect("scene");
    let t0 = std::time::Instant::now();
    let s = synth_file(&path, &dir.join("out"), &SynthOptions::default()).expect("synth");
    println!(
        "synth: {} cameras × {} frames of 400×250 px, 4×4 supersampling: {:.1} s wall ({:.1} s rendering) on {} threads",
        s.cameras,
        s.frames,
        t0.elapsed().as_secs_f64(),
        s.render_time_s,
        rayon::current_num_threads()
    );
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, bench);

fn main() {
    whole_run();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
