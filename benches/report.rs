//! Issue 15's study-scale report: a `process` results folder of the study's size (83,776
//! points = 374 × 224 at 68 µm, 128 frames of 100 ns, every dataset `process` writes, ≈ 1 GB
//! on disk) is built once in `target/bench-report/` — an Al-GPC-like erf shock whose arrival,
//! rise and plateau vary over 1 mm "beads", with DIC-like noise and 2 % failed point-frames —
//! and `shockdic report` (the real binary) is timed on it three times. Prints the wall times,
//! the peak memory (VmHWM of the report process, from /usr/bin/time when present) and the
//! bundle's size on disk. `rm -r target/bench-report` to rebuild the folder.
use std::path::{Path, PathBuf};
use std::process::Command;

use ndarray::Array3;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use shockdic::io::bundle::{create_bundle, BundleFormat, DataView};
use shockdic::io::write_csv;
use shockdic::metrics::{analyze, MetricsConfig};

const NX: usize = 374;
const NY: usize = 224;
const NT: usize = 128;
const PITCH_M: f64 = 68e-6;
const DT_S: f64 = 100e-9;
const T0_S: f64 = 2.0e-6;

fn erf(x: f64) -> f64 {
    libm::erf(x)
}

/// A smooth bead-like pattern in −1 … 1 (sum of incommensurate waves of ~1 mm).
fn beads(x: f64, y: f64) -> f64 {
    let k = std::f64::consts::TAU / 1.1e-3;
    ((k * x).sin() * (0.93 * k * y).cos() + (0.71 * k * (x + y)).sin()) / 2.0
}

fn build(dir: &Path) {
    let np = NX * NY;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(15);
    let noise = Normal::new(0.0, 1.0).expect("normal");
    let t: Vec<f64> = (0..NT).map(|k| T0_S + k as f64 * DT_S).collect();
    let mut x = vec![0.0; np];
    let mut y = vec![0.0; np];
    for j in 0..NY {
        for i in 0..NX {
            x[j * NX + i] = (i as f64 - (NX - 1) as f64 / 2.0) * PITCH_M;
            y[j * NX + i] = ((NY - 1) as f64 / 2.0 - j as f64) * PITCH_M;
        }
    }
    let n = NT * np;
    let f = |len: usize| vec![0.0f64; len];
    let (mut u, mut v, mut w) = (f(n), f(n), f(n));
    let (mut vx, mut vy, mut vz) = (f(n), f(n), f(n));
    let (mut vxf, mut vyf, mut vzf) = (f(n), f(n), f(n));
    let (mut sw, mut svz) = (f(n), f(n));
    let mut rep = vec![0.0f32; n];
    let mut status = vec![0u8; n];
    for p in 0..np {
        let b = beads(x[p], y[p]);
        let arrival = 3.0e-6 + 60e-9 * b;
        let sigma_t = (600e-9 + 150e-9 * b) / 2.563;
        let plateau = 746.0 + 60.0 * b;
        for (k, &tk) in t.iter().enumerate() {
            let q = k * np + p;
            let s = (tk - arrival) / (std::f64::consts::SQRT_2 * sigma_t);
            let clean = 0.5 * plateau * (1.0 + erf(s));
            let rise = (-s * s).exp();
            vz[q] = clean + 12.0 * noise.sample(&mut rng);
            vzf[q] = clean + 4.0 * noise.sample(&mut rng);
            vx[q] = 25.0 * b * rise + 6.0 * noise.sample(&mut rng);
            vy[q] = 18.0 * beads(y[p], x[p]) * rise + 6.0 * noise.sample(&mut rng);
            vxf[q] = 0.5 * vx[q];
            vyf[q] = 0.5 * vy[q];
            w[q] = 0.5 * plateau * sigma_t * 1e-3 * (1.0 + s.max(-5.0));
            u[q] = 1e-7 * noise.sample(&mut rng);
            v[q] = 1e-7 * noise.sample(&mut rng);
            sw[q] = 0.3e-6;
            svz[q] = 12.0;
            rep[q] = 0.05;
            if rng.random::<f64>() < 0.02 {
                status[q] = 1;
                for a in [&mut u, &mut v, &mut w] {
                    a[q] = f64::NAN;
                }
                vz[q] = f64::NAN;
            }
        }
    }
    let grid2 = |a: Vec<f64>| ndarray::Array2::from_shape_vec((NY, NX), a).expect("shape");
    let grid3 = |a: Vec<f64>| Array3::from_shape_vec((NT, NY, NX), a).expect("shape");
    let fields = dir.join("fields");
    let mut b = create_bundle(&fields, BundleFormat::Npy).expect("bundle");
    b.write_dataset("x", DataView::of(&grid2(x.clone())), "m", "specimen x")
        .expect("x");
    b.write_dataset("y", DataView::of(&grid2(y.clone())), "m", "specimen y")
        .expect("y");
    b.write_dataset(
        "z",
        DataView::of(&grid2(vec![0.0; np])),
        "m",
        "out of plane",
    )
    .expect("z");
    b.write_dataset("t", DataView::from(t.as_slice()), "s", "frame times")
        .expect("t");
    for (name, unit, a) in [
        ("U", "m", u),
        ("V", "m", v),
        ("W", "m", w),
        ("sigma_W", "m", sw),
        ("Vx", "m/s", vx),
        ("Vy", "m/s", vy),
        ("Vz", "m/s", vz.clone()),
        ("Vx_filtered", "m/s", vxf),
        ("Vy_filtered", "m/s", vyf),
        ("Vz_filtered", "m/s", vzf),
        ("sigma_Vz", "m/s", svz),
    ] {
        b.write_dataset(name, DataView::of(&grid3(a)), unit, name)
            .expect("dataset");
    }
    let rep = Array3::from_shape_vec((NT, NY, NX), rep).expect("shape");
    b.write_dataset("reprojection_px", DataView::of(&rep), "px", "rms")
        .expect("rep");
    let st = Array3::from_shape_vec((NT, NY, NX), status).expect("shape");
    b.write_dataset("status", DataView::of(&st), "", "0 ok")
        .expect("status");
    b.finish().expect("finish");
    // The macroscale profile: the mean Vz of the 5 mm window's points valid in every frame.
    let win: Vec<usize> = (0..np)
        .filter(|&p| x[p].abs() <= 2.5e-3 && y[p].abs() <= 2.5e-3)
        .filter(|&p| (0..NT).all(|k| vz[k * np + p].is_finite()))
        .collect();
    let ufs: Vec<f64> = (0..NT)
        .map(|k| win.iter().map(|&p| vz[k * np + p]).sum::<f64>() / win.len() as f64)
        .collect();
    write_csv(dir.join("profile.csv"), &["t", "ufs"], &[&t, &ufs]).expect("profile");
    let m = analyze(&t, &ufs, &MetricsConfig::new(6.89e-3, 1483.62)).expect("metrics");
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_string_pretty(&m).expect("json"),
    )
    .expect("report.json");
}

fn size_on_disk(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| {
                    let p = e.path();
                    if p.is_dir() {
                        size_on_disk(&p)
                    } else {
                        e.metadata().map_or(0, |m| m.len())
                    }
                })
                .sum()
        })
        .unwrap_or(0)
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("target/bench-report/out");
    if !dir.join("report.json").is_file() {
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).expect("dir");
        let t0 = std::time::Instant::now();
        build(&dir);
        println!(
            "built the study-scale folder in {:.1} s",
            t0.elapsed().as_secs_f64()
        );
    }
    println!(
        "folder: {} points × {} frames, {:.0} MB on disk",
        NX * NY,
        NT,
        size_on_disk(&dir) as f64 / 1e6
    );
    let bin = env!("CARGO_BIN_EXE_shockdic");
    let time = Path::new("/usr/bin/time").is_file();
    let mut walls = Vec::new();
    for run in 0..3 {
        let mut cmd = if time {
            let mut c = Command::new("/usr/bin/time");
            c.arg("-v").arg(bin);
            c
        } else {
            Command::new(bin)
        };
        let t0 = std::time::Instant::now();
        let out = cmd
            .args(["--quiet", "report"])
            .arg(&dir)
            .output()
            .expect("run shockdic report");
        let wall = t0.elapsed().as_secs_f64();
        assert!(
            out.status.success(),
            "report failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let peak = String::from_utf8_lossy(&out.stderr)
            .lines()
            .find(|l| l.contains("Maximum resident set size"))
            .and_then(|l| l.split(':').nth(1))
            .and_then(|v| v.trim().parse::<f64>().ok())
            .map_or("(install `time` for the peak)".to_owned(), |kb| {
                format!("peak memory {:.0} MB", kb / 1e3)
            });
        println!("report run {run}: {wall:.2} s wall, {peak}");
        walls.push(wall);
    }
    walls.sort_by(f64::total_cmp);
    println!(
        "report: median {:.2} s over 3 runs on {} threads",
        walls[1],
        rayon::current_num_threads()
    );
}
