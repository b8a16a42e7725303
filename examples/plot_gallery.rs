//! Renders one figure of each kind drawn by `shockdic report` with realistic synthetic data,
//! into `target/plot-gallery/`, to look at the chart primitives.
//!
//! ```text
//! cargo run --example plot_gallery
//! ```

use std::path::Path;
use std::time::Instant;

use shockdic::report::plot::{
    line_chart, map_figure, Axis, Colormap, LineChart, MapFigure, MapPanel, Marker, Series,
    SeriesKind, Span,
};

/// Deterministic pseudo-random numbers (splitmix64), so the gallery is the same every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately normal (sum of uniforms).
    fn normal(&mut self) -> f64 {
        (0..6).map(|_| self.next()).sum::<f64>() - 3.0
    }
}

/// Free-surface velocity (m/s) of an erf shock front arriving at `t0_ns` with rise `w_ns`.
fn profile(t_ns: f64, t0_ns: f64, w_ns: f64, plateau: f64) -> f64 {
    let ramp = 0.5 * (1.0 + libm::erf((t_ns - t0_ns) / w_ns));
    plateau * ramp * (1.0 - 0.04 * ((t_ns - t0_ns - 900.0).max(0.0) / 600.0))
}

fn main() -> shockdic::Result<()> {
    let dir = Path::new("target/plot-gallery");
    std::fs::create_dir_all(dir).map_err(|e| shockdic::Error::io(dir, e))?;
    let mut rng = Rng(42);

    // 1. Free-surface velocity profile with arrival, t10, t90 and the plateau window.
    let t: Vec<f64> = (0..=1000).map(|i| i as f64 * 2.0).collect();
    let (t0, w, plateau) = (620.0, 30.0, 452.0);
    let measured: Vec<f64> = t
        .iter()
        .map(|&ti| profile(ti, t0, w, plateau) + 4.0 * rng.normal())
        .collect();
    let fit: Vec<f64> = t.iter().map(|&ti| profile(ti, t0, w, plateau)).collect();
    let chart = LineChart {
        title: "Free-surface velocity, shot 1042 (centre point)".into(),
        x: Axis::linear("time (ns)"),
        y: Axis::linear("free-surface velocity Vz (m/s)"),
        series: vec![
            Series::new(SeriesKind::Line, "measured", t.clone(), measured),
            Series::new(SeriesKind::Dashed, "erf fit", t.clone(), fit),
        ],
        vlines: vec![
            Marker {
                x: 583.0,
                label: "arrival".into(),
            },
            Marker {
                x: 601.0,
                label: "t10".into(),
            },
            Marker {
                x: 639.0,
                label: "t90".into(),
            },
        ],
        spans: vec![Span {
            from: 800.0,
            to: 1400.0,
            label: "plateau window".into(),
        }],
        notes: vec![
            "plateau 452 ± 4 m/s".into(),
            "rise time t90 − t10 = 38 ns".into(),
        ],
        ..LineChart::default()
    };
    let started = Instant::now();
    line_chart(&dir.join("profile.png"), &chart)?;
    println!(
        "profile.png       {:>6.1} ms",
        started.elapsed().as_secs_f64() * 1e3
    );

    // 2. Vz maps at four times: bead-like pattern, NaN holes where correlation failed.
    let (nx, ny) = (240usize, 150usize);
    let beads: Vec<(f64, f64, f64)> = (0..60)
        .map(|_| {
            (
                rng.next() * 12.0 - 6.0,
                rng.next() * 7.5 - 3.75,
                0.25 + 0.35 * rng.next(),
            )
        })
        .collect();
    let holes: Vec<(f64, f64, f64)> = (0..7)
        .map(|_| {
            (
                rng.next() * 12.0 - 6.0,
                rng.next() * 7.5 - 3.75,
                0.15 + 0.25 * rng.next(),
            )
        })
        .collect();
    let times = [560.0, 610.0, 660.0, 900.0];
    let mut panels = Vec::new();
    for &tn in &times {
        let mut v = Vec::with_capacity(nx * ny);
        for r in 0..ny {
            let y = 3.75 - 7.5 * r as f64 / (ny - 1) as f64;
            for c in 0..nx {
                let x = -6.0 + 12.0 * c as f64 / (nx - 1) as f64;
                if holes
                    .iter()
                    .any(|h| (x - h.0).powi(2) + (y - h.1).powi(2) < h.2 * h.2)
                {
                    v.push(f64::NAN);
                    continue;
                }
                // Beads delay the front locally; the front is tilted slightly.
                let delay: f64 = beads
                    .iter()
                    .map(|b| {
                        let d2 = (x - b.0).powi(2) + (y - b.1).powi(2);
                        25.0 * (-d2 / (b.2 * b.2)).exp()
                    })
                    .sum();
                let arrival = 600.0 + 4.0 * x + delay;
                v.push(profile(tn, arrival, 30.0, 452.0) + 6.0 * rng.normal());
            }
        }
        panels.push(MapPanel {
            title: format!("t = {tn:.0} ns"),
            values: v,
            nx,
            ny,
            x_range: (-6.0, 6.0),
            y_range: (3.75, -3.75),
        });
    }
    let fig = MapFigure {
        title: "Free-surface velocity maps, shot 1042".into(),
        panels: panels.clone(),
        columns: 2,
        x_label: "x (mm)".into(),
        y_label: "y (mm)".into(),
        colour_label: "Vz (m/s)".into(),
        range: None,
        colormap: Colormap::Viridis,
        panel_size: (440, 300),
        equal_aspect: true,
    };
    let started = Instant::now();
    let size = map_figure(&dir.join("maps.png"), &fig)?;
    println!(
        "maps.png          {:>6.1} ms  {}x{} px",
        started.elapsed().as_secs_f64() * 1e3,
        size.0,
        size.1
    );

    // 2b. Eight panels of 400×250 cells (raw and filtered at four times): the speed target.
    let big: Vec<MapPanel> = (0..8)
        .map(|i| {
            let src = &panels[i % 4];
            let mut values = Vec::with_capacity(400 * 250);
            for r in 0..250 {
                for c in 0..400 {
                    values.push(src.values[(r * ny / 250) * nx + c * nx / 400]);
                }
            }
            MapPanel {
                title: format!("{}, {}", src.title, if i < 4 { "raw" } else { "filtered" }),
                values,
                nx: 400,
                ny: 250,
                ..src.clone()
            }
        })
        .collect();
    let fig8 = MapFigure {
        title: "Raw and filtered Vz".into(),
        panels: big,
        columns: 4,
        panel_size: (400, 250),
        ..fig.clone()
    };
    let started = Instant::now();
    let size = map_figure(&dir.join("maps_8.png"), &fig8)?;
    println!(
        "maps_8.png        {:>6.1} ms  {}x{} px",
        started.elapsed().as_secs_f64() * 1e3,
        size.0,
        size.1
    );

    // 2c. Transverse velocity, diverging colours centred on zero.
    let vx: Vec<MapPanel> = panels[2..]
        .iter()
        .map(|p| {
            let mut values = p.values.clone();
            for r in 0..ny {
                for c in 1..nx - 1 {
                    let i = r * nx + c;
                    values[i] = 0.5 * (p.values[i + 1] - p.values[i - 1]) * 2.0;
                }
                values[r * nx] = f64::NAN;
                values[r * nx + nx - 1] = f64::NAN;
            }
            MapPanel {
                values,
                ..p.clone()
            }
        })
        .collect();
    let figvx = MapFigure {
        title: "Transverse velocity".into(),
        panels: vx,
        columns: 2,
        colour_label: "Vx (m/s)".into(),
        colormap: Colormap::Diverging,
        ..fig.clone()
    };
    map_figure(&dir.join("maps_diverging.png"), &figvx)?;

    // 3. Histograms of Vz at four times.
    let edges: Vec<f64> = (0..=60).map(|i| i as f64 * 10.0).collect();
    let series = panels
        .iter()
        .map(|p| {
            let mut counts = vec![0.0; 60];
            for &v in p.values.iter().filter(|v| v.is_finite()) {
                let b = (v / 10.0).floor();
                if (0.0..60.0).contains(&b) {
                    counts[b as usize] += 1.0;
                }
            }
            Series::new(SeriesKind::Step, p.title.clone(), edges.clone(), counts)
        })
        .collect();
    line_chart(
        &dir.join("histograms.png"),
        &LineChart {
            title: "Distribution of Vz over the field".into(),
            x: Axis::linear("Vz (m/s)"),
            y: Axis::linear("points per 10 m/s bin"),
            series,
            ..LineChart::default()
        },
    )?;

    // 4. 100 point traces and their mean.
    let tt: Vec<f64> = (0..=400).map(|i| 400.0 + i as f64).collect();
    let mut series = Vec::new();
    let mut mean = vec![0.0; tt.len()];
    for k in 0..100 {
        let t0 = 600.0 + 18.0 * rng.normal();
        let pl = 452.0 + 12.0 * rng.normal();
        let y: Vec<f64> = tt
            .iter()
            .map(|&ti| profile(ti, t0, 25.0, pl) + 3.0 * rng.normal())
            .collect();
        for (m, v) in mean.iter_mut().zip(&y) {
            *m += v / 100.0;
        }
        let label = if k == 0 { "100 points" } else { "" };
        series.push(Series::new(SeriesKind::Faint, label, tt.clone(), y));
    }
    series.push(
        Series::new(SeriesKind::Line, "mean", tt.clone(), mean)
            .colour(1)
            .width(4),
    );
    line_chart(
        &dir.join("traces.png"),
        &LineChart {
            title: "Point traces across the field".into(),
            x: Axis::linear("time (ns)"),
            y: Axis::linear("Vz (m/s)"),
            series,
            ..LineChart::default()
        },
    )?;

    // 5. Log–log power law: strain rate against stress, with the fitted line.
    let stress: Vec<f64> = (0..14).map(|i| 1.5 * 1.22f64.powi(i)).collect();
    let rate: Vec<f64> = stress
        .iter()
        .map(|&s| 2.0e4 * s.powi(4) * (1.0 + 0.25 * rng.normal()).max(0.3))
        .collect();
    let fit_s: Vec<f64> = (0..=50)
        .map(|i| 1.2 * (20.0f64 / 1.2).powf(i as f64 / 50.0))
        .collect();
    let fit_r: Vec<f64> = fit_s.iter().map(|&s| 2.0e4 * s.powi(4)).collect();
    line_chart(
        &dir.join("power_law.png"),
        &LineChart {
            title: "Fourth-power law (Swegle–Grady)".into(),
            x: Axis::log("shock stress σ (GPa)"),
            y: Axis::log("strain rate (1/s)"),
            series: vec![
                Series::new(SeriesKind::Points, "experiments", stress, rate),
                Series::new(SeriesKind::Line, "fit", fit_s, fit_r),
            ],
            notes: vec![
                "strain rate = 2.0×10⁴ σ⁴".into(),
                "(σ in GPa), R² = 0.97".into(),
            ],
            ..LineChart::default()
        },
    )?;

    // 5b. Hugoniot: shock velocity against particle velocity, linear fit and its equation.
    let up: Vec<f64> = (0..12).map(|i| 150.0 + 120.0 * i as f64).collect();
    let us: Vec<f64> = up
        .iter()
        .map(|&u| 2900.0 + 1.49 * u + 40.0 * rng.normal())
        .collect();
    let fit_up = vec![0.0, 1600.0];
    let fit_us: Vec<f64> = fit_up.iter().map(|&u| 2900.0 + 1.49 * u).collect();
    line_chart(
        &dir.join("hugoniot.png"),
        &LineChart {
            title: "Hugoniot of the composite".into(),
            x: Axis::linear("particle velocity up (m/s)"),
            y: Axis::linear("shock velocity Us (m/s)"),
            series: vec![
                Series::new(SeriesKind::Points, "plate-impact shots", up, us),
                Series::new(SeriesKind::Line, "linear fit", fit_up, fit_us),
            ],
            notes: vec!["Us = 2900 + 1.49 up (m/s)".into()],
            ..LineChart::default()
        },
    )?;

    // 6. x–t map of a simulated free surface: x across, time running down.
    let (nx, nt) = (300usize, 250usize);
    let mut values = Vec::with_capacity(nx * nt);
    for r in 0..nt {
        let tn = 400.0 + 800.0 * r as f64 / (nt - 1) as f64;
        for c in 0..nx {
            let x = -5.0 + 10.0 * c as f64 / (nx - 1) as f64;
            let arrival = 600.0 + 30.0 * (2.2 * x).sin() + 8.0 * (7.0 * x).cos();
            values.push(profile(tn, arrival, 25.0, 452.0) + 10.0 * (0.02 * tn + 3.0 * x).sin());
        }
    }
    let size = map_figure(
        &dir.join("xt_map.png"),
        &MapFigure {
            title: "Simulated free surface, x–t".into(),
            panels: vec![MapPanel {
                title: String::new(),
                values,
                nx,
                ny: nt,
                x_range: (-5.0, 5.0),
                y_range: (400.0, 1200.0),
            }],
            columns: 1,
            x_label: "x (mm)".into(),
            y_label: "time (ns)".into(),
            colour_label: "Vz (m/s)".into(),
            panel_size: (800, 500),
            ..MapFigure::default()
        },
    )?;
    println!("xt_map.png        {}x{} px", size.0, size.1);
    println!("gallery in {}", dir.display());
    Ok(())
}
