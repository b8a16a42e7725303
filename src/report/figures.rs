//! The figure families of `report`, each composed from the chart primitives of
//! [`super::plot`] (one theme: fonts, colours, axis labels with units):
//!
//! | file | study | content |
//! |---|---|---|
//! | `profile_N.png` | Fig. 2a | macroscale profile with arrival, t10, t90 and the plateau window |
//! | `vz_maps_N.png` | Fig. 4 | Vz (and Vz_filtered) maps at the times of interest, one colour scale |
//! | `histograms_N.png` | Fig. 5 | normalised Vz histograms overlaid per time, raw and filtered |
//! | `heterogeneity_N.png` | — | std(Vz)/mean(Vz) against time |
//! | `traces_N.png` | Fig. 6 | Vz(t) at the sampled points with their mean |
//! | `arrival_map_N.png` | — | arrival- and rise-time maps |
//! | `arrival_hist_N.png` | — | histogram of the per-point arrival times |
//! | `transverse_maps_N.png` | Fig. 7 | T maps at the times of interest |
//! | `transverse_line_N.png` | Fig. 7 | T along the centre line |
//! | `transverse_mean_N.png` | Fig. 8 | mean T(t) with the relaxation line |
//! | `inplane_profile_0.png` | — | a 2-D run's window-mean Vx, Vy against time (its only figure) |
//! | `us_up.png`, `rise_vs_stress.png`, `stress_vs_strain_rate.png`, `viscosity_vs_stress.png` | Figs. 2b, 3 | several experiments |
//!
//! `N` is the experiment's index (0 for a single folder). A 2-D simulation's free surface is a
//! line of points, so its maps are x–t images.

use std::path::{Path, PathBuf};

use super::plot::{
    line_chart, map_figure, Axis, Colormap, LegendPos, LineChart, MapFigure, MapPanel, Marker,
    Series, SeriesKind, Span,
};
use super::ExperimentReport;
use crate::meso::{nearest_frame, Fields, HistogramStats, VelocityField};
use crate::metrics::fit::FitReport;
use crate::Result;

/// Where a figure belongs in `report.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Section {
    /// The macroscale profile.
    Profile,
    /// Normal-velocity maps, histograms, heterogeneity.
    Normal,
    /// Point traces and arrival times.
    Traces,
    /// Transverse velocity.
    Transverse,
    /// Fits across experiments.
    Fit,
}

/// One figure written.
#[derive(Debug, Clone)]
pub struct Figure {
    /// The PNG file.
    pub path: PathBuf,
    /// A short title (the image's alt text).
    pub title: String,
    /// A one-line caption.
    pub caption: String,
    /// Index of the experiment it shows (`None`: several).
    pub experiment: Option<usize>,
    /// Its section of the report.
    pub section: Section,
}

const NS: f64 = 1e9;
const MM: f64 = 1e3;

fn axis(label: &str) -> Axis {
    Axis {
        label: label.into(),
        log: false,
        range: None,
    }
}

/// A log axis over the whole decades that hold `values`, so that a narrow span of data still
/// gets decade and 2–5 ticks.
fn log_axis(label: &str, values: &[f64]) -> Axis {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite() && **v > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let range = (lo.is_finite() && hi.is_finite()).then(|| {
        let a = 10f64.powf(lo.log10().floor());
        let b = 10f64.powf(hi.log10().ceil());
        (a, if b > a { b } else { 10.0 * a })
    });
    Axis {
        label: label.into(),
        log: true,
        range,
    }
}

fn series(label: &str, x: Vec<f64>, y: Vec<f64>, kind: SeriesKind) -> Series {
    Series {
        label: label.into(),
        x,
        y,
        kind,
        colour: None,
        width: None,
    }
}

struct Writer<'a> {
    dir: &'a Path,
    figs: Vec<Figure>,
}

impl Writer<'_> {
    fn chart(
        &mut self,
        name: &str,
        exp: Option<usize>,
        section: Section,
        caption: String,
        chart: LineChart,
    ) -> Result<()> {
        let path = self.dir.join(name);
        line_chart(&path, &chart)?;
        self.figs.push(Figure {
            path,
            title: chart.title.clone(),
            caption,
            experiment: exp,
            section,
        });
        Ok(())
    }

    fn map(
        &mut self,
        name: &str,
        exp: Option<usize>,
        section: Section,
        caption: String,
        fig: MapFigure,
    ) -> Result<()> {
        let path = self.dir.join(name);
        map_figure(&path, &fig)?;
        self.figs.push(Figure {
            path,
            title: fig.title.clone(),
            caption,
            experiment: exp,
            section,
        });
        Ok(())
    }
}

fn chart(title: String, x: Axis, y: Axis, series: Vec<Series>) -> LineChart {
    LineChart {
        title,
        x,
        y,
        series,
        size: (1000, 650),
        ..LineChart::default()
    }
}

/// Map panels of one `[frame][point]` field at `frames`: the grid itself for a 2-D field
/// (mm axes, row 0 at the top), or one x–t image for a line.
fn map_panels(f: &Fields, values: &[f64], frames: &[usize], label: &str) -> Vec<MapPanel> {
    let nx = f.grid[1];
    let np = f.points();
    let finite_range = |v: &mut dyn Iterator<Item = f64>| {
        v.filter(|x| x.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            })
    };
    if f.is_line() {
        // x–t image: time increases upwards (row 0 at the top is the last frame).
        let nt = f.frames();
        let mut img = vec![f64::NAN; nt * nx];
        for k in 0..nt {
            for i in 0..nx {
                let q = k * np + i;
                if f.valid[q] {
                    img[(nt - 1 - k) * nx + i] = values[q];
                }
            }
        }
        let (x0, x1) = finite_range(&mut f.x_m.iter().copied());
        return vec![MapPanel {
            title: label.into(),
            values: img,
            nx,
            ny: nt,
            x_range: (x0 * MM, x1 * MM),
            y_range: (f.t_s[nt - 1] * NS, f.t_s[0] * NS),
        }];
    }
    frames
        .iter()
        .map(|&k| {
            let vals: Vec<f64> = (0..np)
                .map(|p| {
                    let q = k * np + p;
                    if f.valid[q] {
                        values[q]
                    } else {
                        f64::NAN
                    }
                })
                .collect();
            grid_panel(f, vals, format!("{label}, t = {:.0} ns", f.t_s[k] * NS))
        })
        .collect()
}

/// One map of a per-point value on the grid: mm axes from the mean x of each column and y of
/// each row, row 0 at the top.
fn grid_panel(f: &Fields, values: Vec<f64>, title: String) -> MapPanel {
    let [ny, nx] = f.grid;
    let col = |i: usize| {
        let v: Vec<f64> = (0..ny)
            .map(|j| f.x_m[j * nx + i])
            .filter(|x| x.is_finite())
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let row = |j: usize| {
        let v: Vec<f64> = (0..nx)
            .map(|i| f.y_m[j * nx + i])
            .filter(|x| x.is_finite())
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    MapPanel {
        title,
        values,
        nx,
        ny,
        x_range: (col(0) * MM, col(nx - 1) * MM),
        y_range: (row(0) * MM, row(ny - 1) * MM),
    }
}

fn map_fig(
    f: &Fields,
    title: String,
    panels: Vec<MapPanel>,
    colour: &str,
    cmap: Colormap,
    columns: usize,
) -> MapFigure {
    let line = f.is_line();
    MapFigure {
        title,
        columns: if line { 1 } else { columns.max(1) },
        panels,
        x_label: if line {
            "x (mm)".into()
        } else {
            "specimen x (mm)".into()
        },
        y_label: if line {
            "time (ns)".into()
        } else {
            "specimen y (mm)".into()
        },
        colour_label: colour.into(),
        range: None,
        colormap: cmap,
        panel_size: if line { (900, 600) } else { (420, 320) },
        equal_aspect: !line,
    }
}

fn profile_figure(w: &mut Writer, k: usize, e: &ExperimentReport) -> Result<()> {
    let s = &e.source;
    let c = profile_chart(
        &s.name,
        &s.profile_t_s,
        &s.profile_ufs_mps,
        &s.metrics,
        e.truth.as_ref().map(|t| &t.profile),
    );
    w.chart(
        &format!("profile_{k}.png"),
        Some(k),
        Section::Profile,
        PROFILE_CAPTION.into(),
        c,
    )
}

const PROFILE_CAPTION: &str = "Macroscale normal free-surface velocity with the arrival (10 %) and 90 % crossings and the plateau window (study Fig. 2a).";

/// The macroscale profile chart (study Fig. 2a), with the truth's profile when given.
fn profile_chart(
    name: &str,
    t_s: &[f64],
    ufs: &[f64],
    m: &crate::metrics::ShockMetrics,
    truth: Option<&(Vec<f64>, Vec<f64>)>,
) -> LineChart {
    let t: Vec<f64> = t_s.iter().map(|x| x * NS).collect();
    let mut list = vec![series(
        "u_fs (macroscale)",
        t.clone(),
        ufs.to_vec(),
        SeriesKind::Line,
    )];
    if let Some(tr) = truth {
        list.push(series(
            "truth (same window)",
            tr.0.iter().map(|x| x * NS).collect(),
            tr.1.clone(),
            SeriesKind::Dashed,
        ));
    }
    let mut c = chart(
        format!("{name}: macroscale free-surface velocity"),
        axis("time from contact (ns)"),
        axis("u_fs (m/s)"),
        list,
    );
    c.vlines = vec![
        Marker {
            x: m.arrival_time_s * NS,
            label: format!("arrival t10 = {:.0} ns", m.arrival_time_s * NS),
        },
        Marker {
            x: m.t90_s * NS,
            label: format!("t90 = {:.0} ns", m.t90_s * NS),
        },
    ];
    c.spans = vec![Span {
        from: m.plateau.start_s * NS,
        to: m.plateau.end_s * NS,
        label: "plateau window".into(),
    }];
    c.notes = vec![
        format!("u_fs,H = {:.1} m/s", m.hugoniot_ufs_mps),
        format!(
            "Δt(10–90) = {:.0} ± {:.0} ns",
            m.rise_time_s * NS,
            m.rise_time_se_s * NS
        ),
        format!(
            "U_s = {:.0} m/s, σ = {:.3} GPa",
            m.shock_velocity_mps,
            m.stress_pa / 1e9
        ),
    ];
    c.legend = LegendPos::BottomRight;
    c
}

/// The figure of a report reduced to the macroscale profile (a `--macro-only` folder):
/// `DIR/profile_0.png`.
pub fn macro_profile_figure(
    dir: &Path,
    name: &str,
    t_s: &[f64],
    ufs: &[f64],
    m: &crate::metrics::ShockMetrics,
) -> Result<Figure> {
    let mut w = Writer {
        dir,
        figs: Vec::new(),
    };
    w.chart(
        "profile_0.png",
        Some(0),
        Section::Profile,
        PROFILE_CAPTION.into(),
        profile_chart(name, t_s, ufs, m, None),
    )?;
    w.figs
        .pop()
        .ok_or_else(|| crate::Error::invalid("figures", "no profile figure"))
}

/// The figure of a 2-D run's report: the macroscale window's mean in-plane velocities
/// against time, `DIR/inplane_profile_0.png`.
pub fn inplane_profile_figure(
    dir: &Path,
    name: &str,
    t_s: &[f64],
    vx: &[f64],
    vy: &[f64],
) -> Result<Figure> {
    let t: Vec<f64> = t_s.iter().map(|x| x * NS).collect();
    let mut c = chart(
        format!("{name}: macroscale in-plane velocity (2-D DIC)"),
        axis("time (ns)"),
        axis("window mean velocity (m/s)"),
        vec![
            series("Vx (specimen x)", t.clone(), vx.to_vec(), SeriesKind::Line),
            series("Vy (specimen y)", t, vy.to_vec(), SeriesKind::Dashed),
        ],
    );
    c.legend = LegendPos::Auto;
    let mut w = Writer {
        dir,
        figs: Vec::new(),
    };
    w.chart(
        "inplane_profile_0.png",
        Some(0),
        Section::Profile,
        "Mean in-plane velocities Vx, Vy over the macroscale window against time (2-D DIC of one camera: no Vz).".into(),
        c,
    )?;
    w.figs
        .pop()
        .ok_or_else(|| crate::Error::invalid("figures", "no in-plane figure"))
}

fn fit_figures(w: &mut Writer, exps: &[ExperimentReport], fit: &FitReport) -> Result<()> {
    let ms: Vec<_> = exps.iter().map(|e| &e.source.metrics).collect();
    let up: Vec<f64> = ms.iter().map(|m| m.up_mps).collect();
    let us: Vec<f64> = ms.iter().map(|m| m.shock_velocity_mps).collect();
    let (lo, hi) = up
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let pad = 0.1 * (hi - lo).max(1.0);
    let xs = vec![lo - pad, hi + pad];
    let ys: Vec<f64> = xs.iter().map(|x| fit.us_up.c0 + fit.us_up.s * x).collect();
    let mut c = chart(
        "Shock velocity against particle velocity".into(),
        axis("particle velocity u_p (m/s)"),
        axis("shock velocity U_s (m/s)"),
        vec![
            series("experiments", up.clone(), us, SeriesKind::Points),
            series("linear fit", xs, ys, SeriesKind::Line),
        ],
    );
    c.notes = vec![format!(
        "U_s = {:.0} + {:.3} u_p (m/s), R² = {:.3}",
        fit.us_up.c0, fit.us_up.s, fit.us_up.r_squared
    )];
    w.chart(
        "us_up.png",
        None,
        Section::Fit,
        "Us–up Hugoniot of the experiments with its least-squares line (study Fig. 2b).".into(),
        c,
    )?;

    let sigma: Vec<f64> = ms.iter().map(|m| m.stress_pa / 1e9).collect();
    let rise: Vec<f64> = ms.iter().map(|m| m.rise_time_s * NS).collect();
    let rate: Vec<f64> = ms.iter().map(|m| m.strain_rate_per_s).collect();
    let power = |x: &[f64], a: f64, b: f64| -> (Vec<f64>, Vec<f64>) {
        let (lo, hi) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(p, q), &v| {
                (p.min(v), q.max(v))
            });
        let xs: Vec<f64> = (0..=20)
            .map(|i| lo / 1.05 * ((hi * 1.05) / (lo / 1.05)).powf(i as f64 / 20.0))
            .collect();
        let ys = xs.iter().map(|v| 10f64.powf(a + b * v.log10())).collect();
        (xs, ys)
    };
    let r = &fit.rise_time_vs_stress;
    let (fx, fy) = power(&sigma, r.a, r.b);
    let mut c = chart(
        "Rise time against shock stress".into(),
        log_axis("shock stress σ (GPa)", &sigma),
        log_axis("rise time Δt (ns)", &rise),
        vec![
            series("experiments", sigma.clone(), rise, SeriesKind::Points),
            series("power-law fit", fx, fy, SeriesKind::Line),
        ],
    );
    c.notes = vec![format!(
        "log10 Δt[ns] = {:.3} {:+.3} log10 σ[GPa]",
        r.a, r.b
    )];
    w.chart(
        "rise_vs_stress.png",
        None,
        Section::Fit,
        "Rise time against stress on log–log axes with the fitted power law (study Fig. 3a)."
            .into(),
        c,
    )?;

    let q = &fit.stress_vs_strain_rate;
    let (fx, fy) = power(&rate, q.a, q.b);
    let mut c = chart(
        "Shock stress against strain rate".into(),
        log_axis("strain rate ε̇ (1/s)", &rate),
        log_axis("shock stress σ (GPa)", &sigma),
        vec![
            series("experiments", rate, sigma.clone(), SeriesKind::Points),
            series("power-law fit", fx, fy, SeriesKind::Line),
        ],
    );
    c.notes = vec![
        format!("log10 σ[GPa] = {:.3} {:+.3} log10 ε̇[1/s]", q.a, q.b),
        format!("ε̇ ∝ σ^{:.2}", fit.strain_rate_exponent),
    ];
    w.chart(
        "stress_vs_strain_rate.png",
        None,
        Section::Fit,
        "Stress against strain rate on log–log axes with the fitted power law (study Fig. 3b)."
            .into(),
        c,
    )?;

    let visc: Vec<(f64, f64)> = ms
        .iter()
        .filter_map(|m| m.shock_viscosity_pa_s.map(|v| (m.stress_pa / 1e9, v)))
        .collect();
    if !visc.is_empty() {
        let c = chart(
            "Shock viscosity against shock stress".into(),
            axis("shock stress σ (GPa)"),
            axis("shock viscosity η (Pa·s)"),
            vec![series(
                "η = 0.25 S σ Δt",
                visc.iter().map(|v| v.0).collect(),
                visc.iter().map(|v| v.1).collect(),
                SeriesKind::Points,
            )],
        );
        w.chart(
            "viscosity_vs_stress.png",
            None,
            Section::Fit,
            "Shock viscosity η = 0.25·S·σ·Δt (Grady 2010) against stress (study Fig. 3c).".into(),
            c,
        )?;
    }
    Ok(())
}

/// Draw every figure family for the experiments (and their fit) into `dir`.
pub fn draw_all(
    dir: &Path,
    exps: &[ExperimentReport],
    fit: Option<&FitReport>,
) -> Result<Vec<Figure>> {
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
    let mut w = Writer {
        dir,
        figs: Vec::new(),
    };
    for (k, e) in exps.iter().enumerate() {
        profile_figure(&mut w, k, e)?;
        meso_figures(&mut w, k, e)?;
    }
    if let Some(fit) = fit {
        fit_figures(&mut w, exps, fit)?;
    }
    Ok(w.figs)
}

/// Nearest frame of each time of interest.
fn frames_of(f: &Fields, times: &[f64]) -> Vec<usize> {
    times.iter().map(|&t| nearest_frame(&f.t_s, t)).collect()
}

/// Probability density of a histogram (counts / (n · bin width)), as a step series.
fn density(h: &HistogramStats) -> (Vec<f64>, Vec<f64>) {
    let n: u64 = h.counts.iter().sum();
    let y = h
        .counts
        .iter()
        .zip(h.bin_edges.windows(2))
        .map(|(&c, e)| c as f64 / (n.max(1) as f64 * (e[1] - e[0])))
        .collect();
    (h.bin_edges.clone(), y)
}

/// Freedman–Diaconis histogram of finite values (Freedman & Diaconis 1981), 10–60 bins.
fn simple_histogram(v: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
    let mut x: Vec<f64> = v.iter().copied().filter(|a| a.is_finite()).collect();
    if x.len() < 2 {
        return None;
    }
    x.sort_by(f64::total_cmp);
    let q = |p: f64| x[((x.len() - 1) as f64 * p).round() as usize];
    let (lo, hi) = (x[0], x[x.len() - 1]);
    if hi <= lo {
        return None;
    }
    let iqr = q(0.75) - q(0.25);
    let width = 2.0 * iqr / (x.len() as f64).cbrt();
    let bins = if width > 0.0 {
        (((hi - lo) / width).ceil() as usize).clamp(10, 60)
    } else {
        10
    };
    let edges: Vec<f64> = (0..=bins)
        .map(|i| lo + (hi - lo) * i as f64 / bins as f64)
        .collect();
    let mut counts = vec![0.0; bins];
    for a in &x {
        let k = (((a - lo) / (hi - lo)) * bins as f64).floor() as usize;
        counts[k.min(bins - 1)] += 1.0;
    }
    Some((edges, counts))
}

fn normal_figures(w: &mut Writer, k: usize, e: &ExperimentReport) -> Result<()> {
    let f = &e.source.fields;
    let st = &e.stats;
    let name = &e.source.name;
    let frames = frames_of(f, &st.times_s);
    // Vz maps (raw and filtered on one colour scale), or the x–t image of a line.
    let mut panels = map_panels(f, &f.vz_mps, &frames, "Vz");
    if let Some(vf) = &f.vz_filtered_mps {
        panels.extend(map_panels(f, vf, &frames, "Vz filtered"));
    }
    let cols = if f.is_line() { 1 } else { frames.len() };
    let caption = if f.is_line() {
        "Normal free-surface velocity along the line against time (x–t image).".to_owned()
    } else {
        format!(
            "Normal velocity Vz at the times of interest{}, one colour scale (study Fig. 4).",
            if f.vz_filtered_mps.is_some() {
                ", raw (top) and non-locally filtered (bottom)"
            } else {
                ""
            }
        )
    };
    w.map(
        &format!("vz_maps_{k}.png"),
        Some(k),
        Section::Normal,
        caption,
        map_fig(
            f,
            format!("{name}: normal velocity Vz"),
            panels,
            "Vz (m/s)",
            Colormap::Viridis,
            cols,
        ),
    )?;
    // Normalised histograms, one figure per field (and the truth's, on the same times).
    let truth_hs: Vec<&HistogramStats> = e
        .truth
        .as_ref()
        .map(|tr| {
            tr.stats
                .histograms
                .iter()
                .filter(|h| h.field == VelocityField::Vz)
                .collect()
        })
        .unwrap_or_default();
    let sets = [
        (
            st.histograms
                .iter()
                .filter(|h| h.field == VelocityField::Vz)
                .collect::<Vec<_>>(),
            format!("histograms_{k}.png"),
            "Vz",
            "",
        ),
        (
            st.histograms
                .iter()
                .filter(|h| h.field == VelocityField::VzFiltered)
                .collect(),
            format!("histograms_filtered_{k}.png"),
            "Vz filtered",
            "",
        ),
        (
            truth_hs,
            format!("histograms_truth_{k}.png"),
            "Vz",
            " — truth at the same points",
        ),
    ];
    for (hs, file, label, what) in sets {
        if hs.is_empty() {
            continue;
        }
        let list: Vec<Series> = hs
            .iter()
            .map(|h| {
                let (x, y) = density(h);
                let mut s = series(
                    &format!("t = {:.0} ns", h.time_s * NS),
                    x,
                    y,
                    SeriesKind::Step,
                );
                // One colour per time of interest, the same in every histogram figure.
                s.colour = st.times_s.iter().position(|&t| t == h.time_s);
                s
            })
            .collect();
        let c = chart(
            format!("{name}: {label} normalised by its spatial mean{what}"),
            axis(&format!("{label} / mean {label} (1)")),
            axis("probability density (1)"),
            list,
        );
        let caption = if what.is_empty() {
            format!("Histograms of {label} normalised by its spatial mean at the times of interest (study Fig. 5).")
        } else {
            "The same histograms of the truth's Vz at the same material points and times: the difference of widths is the DIC's blur and noise.".to_owned()
        };
        w.chart(&file, Some(k), Section::Normal, caption, c)?;
    }
    let h = &st.heterogeneity;
    let t: Vec<f64> = h.t_s.iter().map(|x| x * NS).collect();
    let mut list = vec![series(
        "Vz",
        t.clone(),
        h.std_normalized.clone(),
        SeriesKind::Line,
    )];
    if let Some(sf) = &h.std_normalized_filtered {
        list.push(series("Vz filtered", t, sf.clone(), SeriesKind::Line));
    }
    let mut c = chart(
        format!("{name}: heterogeneity of the normal velocity"),
        axis("time from contact (ns)"),
        axis("std(Vz) / mean(Vz) (1)"),
        list,
    );
    c.vlines = st
        .times_s
        .iter()
        .map(|&t| Marker {
            x: t * NS,
            label: format!("{:.0}", t * NS),
        })
        .collect();
    w.chart(
        &format!("heterogeneity_{k}.png"),
        Some(k),
        Section::Normal,
        format!(
            "Spatial standard deviation of Vz over its mean against time (frames whose mean is below {:.0} % of the peak mean are left out); markers at the times of interest (ns).",
            h.min_mean_fraction * 100.0
        ),
        c,
    )
}

fn trace_figures(w: &mut Writer, k: usize, e: &ExperimentReport) -> Result<()> {
    let f = &e.source.fields;
    let st = &e.stats;
    let name = &e.source.name;
    let t: Vec<f64> = f.t_s.iter().map(|x| x * NS).collect();
    let mut list: Vec<Series> = st
        .points
        .iter()
        .map(|p| series("", t.clone(), p.vz_mps.clone(), SeriesKind::Faint))
        .collect();
    let nt = f.frames();
    let mean: Vec<f64> = (0..nt)
        .map(|i| {
            let v: Vec<f64> = st
                .points
                .iter()
                .map(|p| p.vz_mps[i])
                .filter(|x| x.is_finite())
                .collect();
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        })
        .collect();
    list.push(series(
        &format!("mean of the {} traces", st.points.len()),
        t.clone(),
        mean,
        SeriesKind::Line,
    ));
    list.push(series(
        "macroscale profile",
        e.source.profile_t_s.iter().map(|x| x * NS).collect(),
        e.source.profile_ufs_mps.clone(),
        SeriesKind::Dashed,
    ));
    let field = st.traces_field.name();
    let c = chart(
        format!("{name}: {field} at {} points (faint)", st.points.len()),
        axis("time from contact (ns)"),
        axis(&format!("{field} (m/s)")),
        list,
    );
    w.chart(
        &format!("traces_{k}.png"),
        Some(k),
        Section::Traces,
        format!(
            "{field}(t) at {} points spread over the valid region (faint), their mean and the macroscale profile (study Fig. 6).",
            st.points.len()
        ),
        c,
    )?;
    let maps = &st.maps;
    if f.is_line() {
        let x: Vec<f64> = f.x_m.iter().map(|v| v * MM).collect();
        let ns = |v: &[f64]| v.iter().map(|a| a * NS).collect::<Vec<f64>>();
        let mut a = series(
            "arrival (10 %)",
            x.clone(),
            ns(&maps.arrival_time_s),
            SeriesKind::Line,
        );
        a.colour = Some(0);
        let mut r = series(
            "rise time (10–90 %)",
            x,
            ns(&maps.rise_time_s),
            SeriesKind::Line,
        );
        r.colour = Some(1);
        let c = chart(
            format!("{name}: arrival and rise time along the line"),
            axis("x (mm)"),
            axis("time (ns)"),
            vec![a, r],
        );
        w.chart(
            &format!("arrival_map_{k}.png"),
            Some(k),
            Section::Traces,
            "Per-point arrival time (10 % of its own plateau) and 10–90 rise time along the free surface.".into(),
            c,
        )?;
    } else {
        for (file, title, vals, label) in [
            (
                format!("arrival_map_{k}.png"),
                "arrival time (10 %)",
                &maps.arrival_time_s,
                "arrival time (ns)",
            ),
            (
                format!("rise_map_{k}.png"),
                "10–90 rise time",
                &maps.rise_time_s,
                "rise time (ns)",
            ),
        ] {
            let ns: Vec<f64> = vals.iter().map(|a| a * NS).collect();
            let panels = vec![grid_panel(f, ns, format!("per-point {title}"))];
            w.map(
                &file,
                Some(k),
                Section::Traces,
                format!("Map of each point's {title} (grey: not estimated)."),
                map_fig(
                    f,
                    format!("{name}: {title}"),
                    panels,
                    label,
                    Colormap::Viridis,
                    1,
                ),
            )?;
        }
    }
    if let Some((edges, counts)) = simple_histogram(&maps.arrival_time_s) {
        let x: Vec<f64> = edges.iter().map(|a| a * NS).collect();
        let mut c = chart(
            format!("{name}: arrival times of {} points", st.arrival.points),
            axis("arrival time (ns)"),
            axis("points"),
            vec![series(
                "arrival (10 % of each point's plateau)",
                x,
                counts,
                SeriesKind::Step,
            )],
        );
        c.vlines = vec![
            Marker {
                x: st.arrival.p05_s * NS,
                label: "P5".into(),
            },
            Marker {
                x: st.arrival.median_s * NS,
                label: "median".into(),
            },
            Marker {
                x: st.arrival.p95_s * NS,
                label: "P95".into(),
            },
        ];
        c.notes = vec![
            format!("P5–P95 {:.0} ns", st.arrival.p05_p95_s * NS),
            format!("P10–P90 {:.0} ns", st.arrival.p10_p90_s * NS),
            format!("min–max {:.0} ns", st.arrival.min_max_s * NS),
        ];
        w.chart(
            &format!("arrival_hist_{k}.png"),
            Some(k),
            Section::Traces,
            "Histogram of the per-point arrival times with their P5, median and P95.".into(),
            c,
        )?;
    }
    Ok(())
}

fn transverse_figures(w: &mut Writer, k: usize, e: &ExperimentReport) -> Result<()> {
    let Some(tr) = &e.stats.transverse else {
        return Ok(());
    };
    let f = &e.source.fields;
    let name = &e.source.name;
    // T maps at the times of interest (x–t image of |Vx| on a line).
    let (panels, cols) = if f.is_line() {
        let np = f.points();
        let vx = f.vx_mps.as_deref().unwrap_or(&[]);
        let vy = f.vy_mps.as_deref();
        let t: Vec<f64> = (0..f.frames() * np)
            .map(|q| {
                let a = vx.get(q).copied().unwrap_or(f64::NAN);
                let b = vy.map_or(0.0, |v| v[q]);
                a.hypot(b)
            })
            .collect();
        (map_panels(f, &t, &[], "T"), 1)
    } else {
        let panels = tr
            .maps_mps
            .iter()
            .zip(&tr.times_s)
            .map(|(m, &t)| grid_panel(f, m.clone(), format!("T, t = {:.0} ns", t * NS)))
            .collect::<Vec<_>>();
        let n = panels.len();
        (panels, n)
    };
    w.map(
        &format!("transverse_maps_{k}.png"),
        Some(k),
        Section::Transverse,
        "Transverse velocity T = √(Vx² + Vy²) at the times of interest (study Fig. 7).".into(),
        map_fig(
            f,
            format!("{name}: transverse velocity T"),
            panels,
            "T (m/s)",
            Colormap::Viridis,
            cols,
        ),
    )?;
    let x: Vec<f64> = tr.line_x_m.iter().map(|v| v * MM).collect();
    let list = tr
        .line_t_mps
        .iter()
        .zip(&tr.times_s)
        .map(|(v, &t)| {
            series(
                &format!("t = {:.0} ns", t * NS),
                x.clone(),
                v.clone(),
                SeriesKind::Line,
            )
        })
        .collect();
    let mut c = chart(
        format!("{name}: T along the line y = {:.2} mm", tr.line_y_m * MM),
        axis("x (mm)"),
        axis("T (m/s)"),
        list,
    );
    c.notes = tr
        .ripple_rms_mps
        .iter()
        .zip(&tr.times_s)
        .map(|(r, &t)| format!("ripple {:.0} ns: {r:.1} m/s RMS", t * NS))
        .collect();
    w.chart(
        &format!("transverse_line_{k}.png"),
        Some(k),
        Section::Transverse,
        format!(
            "Transverse velocity along the horizontal line through the field centre; ripple = RMS about a {:.0} mm running mean (study Fig. 7).",
            tr.ripple_window_m * MM
        ),
        c,
    )?;
    let t: Vec<f64> = tr.t_s.iter().map(|v| v * NS).collect();
    let mut list = vec![series(
        "mean T",
        t.clone(),
        tr.mean_t_mps.clone(),
        SeriesKind::Line,
    )];
    let plateau_start = e.source.metrics.plateau.start_s;
    if let Some(slope) = tr.relaxation_slope_mps2 {
        // The least-squares line passes through the mean point of the fitted segment.
        let seg: Vec<(f64, f64)> = tr
            .t_s
            .iter()
            .zip(&tr.mean_t_mps)
            .filter(|(t, v)| **t >= tr.peak_time_s && **t <= plateau_start && v.is_finite())
            .map(|(t, v)| (*t, *v))
            .collect();
        if seg.len() >= 2 {
            let n = seg.len() as f64;
            let (mt, mv) = (
                seg.iter().map(|s| s.0).sum::<f64>() / n,
                seg.iter().map(|s| s.1).sum::<f64>() / n,
            );
            let ends = [seg[0].0, seg[seg.len() - 1].0];
            list.push(series(
                "relaxation (least squares)",
                ends.iter().map(|t| t * NS).collect(),
                ends.iter().map(|t| mv + slope * (t - mt)).collect(),
                SeriesKind::Dashed,
            ));
        }
    }
    let mut c = chart(
        format!("{name}: mean transverse velocity"),
        axis("time from contact (ns)"),
        axis("mean T (m/s)"),
        list,
    );
    c.spans = vec![Span {
        from: plateau_start * NS,
        to: e.source.metrics.plateau.end_s * NS,
        label: "plateau window".into(),
    }];
    c.notes = vec![
        format!(
            "peak {:.1} m/s at {:.0} ns ({:.1} % of the plateau)",
            tr.peak_mps,
            tr.peak_time_s * NS,
            tr.peak_percent_of_plateau
        ),
        format!("relaxed {:.1} m/s", tr.relaxed_mps),
        tr.relaxation_slope_mps2
            .map_or("relaxation slope: —".into(), |s| {
                format!("relaxation slope {s:.2e} m/s²")
            }),
        tr.noise_floor_mps.map_or("noise floor: —".into(), |n| {
            format!("noise floor {n:.1} m/s")
        }),
    ];
    w.chart(
        &format!("transverse_mean_{k}.png"),
        Some(k),
        Section::Transverse,
        "Mean transverse velocity against time with its peak and the least-squares relaxation line to the plateau window (study Fig. 8).".into(),
        c,
    )
}

fn meso_figures(w: &mut Writer, k: usize, e: &ExperimentReport) -> Result<()> {
    normal_figures(w, k, e)?;
    trace_figures(w, k, e)?;
    transverse_figures(w, k, e)
}
