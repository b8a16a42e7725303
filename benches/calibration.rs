//! Cost of the calibration stages on rendered views: dot detection and numbering of one
//! 1024×768 view, and the whole calibration (Zhang, bundle adjustments, bias correction) of
//! the study-like 20-view stereo set from detected centres.
use criterion::{criterion_group, criterion_main, Criterion};
use shockdic::calibration::{self, detect, CalibrationConfig, Target};
use shockdic::synthetic::dots::{self, DotsRenderConfig};

fn target() -> Target {
    Target::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/targets/grid-9x9-2mm.toml"),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let t = target();
    let rig = dots::moderate_rig(1);
    let pose = dots::random_poses(&t, &rig.cameras[..1], 1, &rig.sampling)
        .unwrap_or_else(|e| panic!("{e}"))[0];
    let frame = dots::render_view(
        &rig.cameras[0].0,
        &pose,
        &t,
        &DotsRenderConfig::default(),
        0,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    c.bench_function("detect_grid_1024x768", |b| {
        b.iter(|| {
            detect::detect_grid(&frame, &t, &Default::default()).unwrap_or_else(|e| panic!("{e}"))
        })
    });

    let rig = dots::study_like_rig(7);
    let poses =
        dots::random_poses(&t, &rig.cameras, 20, &rig.sampling).unwrap_or_else(|e| panic!("{e}"));
    let views = dots::render_views(&rig.cameras, &poses, &t, &DotsRenderConfig::default())
        .unwrap_or_else(|e| panic!("{e}"));
    let mut cfg = CalibrationConfig::default();
    cfg.bundle.free_distortion = [true, false, false, false, false];
    let pts = calibration::detect_views(&views, &t, &cfg.detect);
    let sizes = [(400, 250), (400, 250)];
    let mut g = c.benchmark_group("calibrate_points_study_20_views");
    g.sample_size(10);
    g.bench_function("stereo", |b| {
        b.iter(|| {
            calibration::calibrate_points(&pts, &sizes, &t, &cfg).unwrap_or_else(|e| panic!("{e}"))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
