//! Time the writers of a displacement field (`Field::write_csv`, `Field::write_npy`) on a
//! field of the OpenCorr comparison's size (400×250 frame, subset 21, step 1: 374 × 224 =
//! 83,776 points), against the CSV writer they replaced (`writeln!` with `{}` per value).
//!
//! ```sh
//! cargo run --release --example field_output                 # best of 7 wall times, bytes compared
//! valgrind --tool=callgrind target/release/examples/field_output MODE   # MODE: build|display|csv|npy
//! ```
//!
//! The field's values are drawn to look like a correlated noisy pair (full-precision u, v near
//! (0.3, 0.7) px, gradients ~1e-3, σ ~5e-3 px, 5 % failed points with NaN u, v); `build` only
//! builds the field, so a writer's instruction count is its mode's total minus `build`'s.
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use shockdic::correlation::{Field, FieldPoint, PointStatus};

fn field() -> Field {
    let (nx, ny) = (374, 224);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(18);
    let n = Normal::new(0.0, 1.0).expect("normal");
    let mut points = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let failed = rng.random::<f64>() < 0.05;
            let g = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus| 1e-3 * n.sample(rng);
            let nan_if = |v: f64| if failed { f64::NAN } else { v };
            points.push(FieldPoint {
                x: (13 + i) as f64,
                y: (13 + j) as f64,
                u: nan_if(0.3 + 0.01 * n.sample(&mut rng)),
                v: nan_if(0.7 + 0.01 * n.sample(&mut rng)),
                du_dx: nan_if(g(&mut rng)),
                du_dy: nan_if(g(&mut rng)),
                dv_dx: nan_if(g(&mut rng)),
                dv_dy: nan_if(g(&mut rng)),
                cc: 1.0 - 0.01 * rng.random::<f64>(),
                iterations: rng.random_range(1..6),
                status: if failed {
                    PointStatus::LowCorrelation
                } else {
                    PointStatus::Converged
                },
                sigma_u_px: nan_if(0.005 * (1.0 + 0.1 * n.sample(&mut rng))),
                sigma_v_px: nan_if(0.005 * (1.0 + 0.1 * n.sample(&mut rng))),
            });
        }
    }
    Field {
        nx,
        ny,
        subset_px: 21,
        step_px: 1,
        points,
    }
}

/// The CSV writer before `correlation::output` (`Display` through `writeln!`).
fn write_csv_display(f: &Field, path: &Path) -> shockdic::Result<()> {
    shockdic::io::write_atomic_with(path, |w| {
        writeln!(
            w,
            "x,y,u,v,cc,status,sigma_u,sigma_v,du_dx,du_dy,dv_dx,dv_dy,iterations,\
             x_px,y_px,u_px,v_px,sigma_u_px,sigma_v_px"
        )?;
        for p in &f.points {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                p.x,
                p.y,
                p.u,
                p.v,
                p.cc,
                p.status,
                p.sigma_u_px,
                p.sigma_v_px,
                p.du_dx,
                p.du_dy,
                p.dv_dx,
                p.dv_dy,
                p.iterations,
                p.x,
                p.y,
                p.u,
                p.v,
                p.sigma_u_px,
                p.sigma_v_px
            )?;
        }
        Ok(())
    })
}

fn best_of<F: FnMut() -> shockdic::Result<()>>(runs: usize, mut f: F) -> anyhow::Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let t = Instant::now();
        f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn main() -> anyhow::Result<()> {
    let mode = std::env::args().nth(1).unwrap_or_default();
    let dir = tempfile_dir()?;
    let (old, new, npy) = (
        dir.join("display.csv"),
        dir.join("ryu.csv"),
        dir.join("field.npy"),
    );
    let f = field();
    match mode.as_str() {
        "build" => {}
        "display" => write_csv_display(&f, &old)?,
        "csv" => f.write_csv(&new)?,
        "npy" => f.write_npy(&npy)?,
        "" => {
            let t_old = best_of(7, || write_csv_display(&f, &old))?;
            let t_new = best_of(7, || f.write_csv(&new))?;
            let t_npy = best_of(7, || f.write_npy(&npy))?;
            let same = std::fs::read(&old)? == std::fs::read(&new)?;
            let size = |p: &Path| std::fs::metadata(p).map(|m| m.len() as f64 / 1e6);
            println!(
                "{} points: Display CSV {:.1} ms, ryu CSV {:.1} ms ({:.1}× faster, {:.1} MB, \
                 bytes identical: {same}), npy {:.1} ms ({:.1} MB)",
                f.points.len(),
                1e3 * t_old,
                1e3 * t_new,
                t_old / t_new,
                size(&new)?,
                1e3 * t_npy,
                size(&npy)?
            );
            anyhow::ensure!(same, "the two CSV writers differ");
        }
        other => anyhow::bail!("unknown mode `{other}`: build, display, csv, npy or none"),
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

/// A fresh folder under the system's temporary directory.
fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("shockdic-field-output-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}
